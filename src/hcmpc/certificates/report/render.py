"""Readable text and notebook (HTML) renderings of a certification report.

Both read the report's JSON form (:meth:`CertificationReport.to_dict`), so the
CLI, ``print(report)`` and a notebook show the same thing:

* one header, then the assumptions (each ``holds / fails / not checked``,
  with the effect and the fix of a failed one), the certificates (one line
  each; a reason shared by several is printed once, under ``reasons``, and
  referred to as ``[1]``; a failed assumption is referred to as ``[A1]``), the
  computed constants, the bounds at ``x0`` with ``J`` and whether it is
  truncated, then findings and notes;
* no empty headings: a section without content is left out;
* solver internals (KKT residuals, HPIPM or DAQP status codes) only with
  ``verbose=True``; the JSON keeps them always.
"""

from __future__ import annotations

import html
import re
from typing import Any

from hcmpc._display import fmt

#: words that mark a parenthesised solver detail (shown only when verbose)
_INTERNALS = re.compile(r"KKT|HPIPM|exitflag|IPOPT|Solve_|iterations|active-set|status \d")
#: the bound each certificate gives at x0 (``J <= V/alpha``, ``J >= V/(1-omega)``)
_BOUND_SIDES = (("upper_by", "J <= "), ("lower_by", "J >= "))


def plain(text: str, verbose: bool = False) -> str:
    """``text`` without parenthesised solver internals (unless ``verbose``)."""
    if verbose or "(" not in text:
        return text
    out, i = [], 0
    while i < len(text):
        if text[i] == "(":
            depth, j = 0, i
            while j < len(text):
                depth += {"(": 1, ")": -1}.get(text[j], 0)
                if depth == 0:
                    break
                j += 1
            group = text[i: j + 1]
            if _INTERNALS.search(group):
                while out and out[-1] == " ":
                    out.pop()
                i = j + 1
                continue
            out.append(group)
            i = j + 1
            continue
        out.append(text[i])
        i += 1
    return "".join(out)


def _labels(report: dict[str, Any]) -> dict[str, str]:
    return {name: f"A{i}" for i, name in enumerate(report.get("assumptions") or {}, 1)}


def _split(text: str) -> list[str]:
    """``text`` split at the ``"; "`` outside parentheses."""
    parts, depth, last = [], 0, 0
    for i, ch in enumerate(text):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if depth == 0 and text.startswith("; ", i):
            parts.append(text[last:i])
            last = i + 2
    return [p for p in [*parts, text[last:]] if p]


def _reason_parts(cert: dict[str, Any]) -> list[str]:
    parts = _split(cert.get("reason") or "")
    return parts + ([f"bounds nothing yet: {cert['caveat']}"] if cert.get("caveat") else [])


def _reasons(report: dict[str, Any], verbose: bool) -> tuple[dict[str, str], list[str]]:
    """Each certificate's reason text, shared parts replaced by references, and the footnotes."""
    certs = report.get("certificates") or {}
    labels = _labels(report)
    count: dict[str, int] = {}
    for cert in certs.values():
        for part in _reason_parts(cert):
            count[part] = count.get(part, 0) + 1
    notes: dict[str, str] = {}
    out: dict[str, str] = {}
    for name, cert in certs.items():
        refs = []
        for part in _reason_parts(cert):
            ref = next((f"[{labels[a]}]" for a in labels if part.startswith(MARKERS.get(a, "\0"))),
                       None)
            if ref is None and count[part] > 1:
                ref = notes.setdefault(part, f"[{len(notes) + 1}]")
            refs.append(ref or plain(part, verbose))
        out[name] = "; ".join(refs)
    foot = [f"  {ref} {plain(part, verbose)}" for part, ref in notes.items()]
    return out, foot


def _assumption_lines(report: dict[str, Any], verbose: bool, config: str) -> list[str]:
    lines = []
    for name, label in _labels(report).items():
        a = report["assumptions"][name]
        status = a.get("status", "")
        lines.append(f"  [{label}] {a.get('statement')}: {status.upper() if status == 'fails' else status}"
                     + (f" ({plain(a['reason'], verbose)})" if status != "fails" and a.get("reason")
                        else ""))
        if status == "fails":
            lines.append(f"       {plain(a.get('reason') or '', verbose)}")
        if a.get("effect") and status != "holds":
            lines.append(f"       effect: {a['effect']}")
        if a.get("fix"):
            fix = a["fix"].replace("CONFIG", config)
            lines += [f"       fix: {row}" if k == 0 else f"            {row}"
                      for k, row in enumerate(fix.splitlines())]
    return lines


def _bound_of(report: dict[str, Any], name: str) -> str:
    bounds = report.get("bounds") or {}
    for key, prefix in _BOUND_SIDES:
        value = (bounds.get(key) or {}).get(name)
        if value is not None:
            return prefix + fmt(value, 8)
    return ""


def _certificate_lines(report: dict[str, Any], verbose: bool) -> tuple[list[str], list[str]]:
    certs = report.get("certificates") or {}
    reasons, foot = _reasons(report, verbose)
    width = max((len(k) for k in certs), default=0)
    lines = []
    for name, cert in certs.items():
        status = cert.get("status", "")
        verdict = "ESTIMATE (not a guarantee)" if status == "estimate" else status
        if status == "certified" and cert.get("method") == "global" and cert.get("gap"):
            verdict += f" (attained {fmt(cert.get('witness_value'))}, gap {cert['gap']:.2g})"
        if reasons[name]:
            verdict += f"{', ' if status == 'certified' else ': '}{reasons[name]}"
        bound = _bound_of(report, name)
        extra = "  ".join(x for x in (bound and f"[{bound}]", cert.get("equation") and
                                      f"({cert['equation']})") if x)
        lines.append(f"  {name:<{width}}  {fmt(cert.get('value')):<16} {verdict}"
                     + (f"  {extra}" if extra else ""))
    return lines, foot


def _constant_lines(report: dict[str, Any]) -> list[str]:
    consts = report.get("constants") or {}
    known = {k: v for k, v in consts.items() if v is not None}
    width = max((len(k) for k in known), default=0)
    lines = [f"  {k:<{width}}  {fmt(v)}" for k, v in known.items()]
    missing = [k for k, v in consts.items() if v is None]
    if missing:
        lines.append(f"  not computed: {', '.join(missing)} (see the certificates' reasons)")
    return lines


def _j_note(b: dict[str, Any], report: dict[str, Any]) -> str:
    steps = b.get("closed_loop_steps")
    if b.get("closed_loop_truncated"):
        return (f"truncated after {steps:.0f} steps: a lower estimate of the infinite-horizon J, "
                "compared with the upper bound only")
    return (f"complete ({steps:.0f} steps)" if steps is not None
            else str(b.get("closed_loop_status")))


def _bound_lines(report: dict[str, Any]) -> list[str]:
    b = report.get("bounds") or {}
    if not b:
        return []
    lines = [f"  V(x0)  {fmt(b.get('value'))}"]
    for key, label, by in (("upper", "upper", "upper_by"), ("lower", "lower", "lower_by")):
        who = ", ".join(f"{k} {fmt(v, 8)}" for k, v in (b.get(by) or {}).items())
        source = f" (by {who})" if who else (
            " (no certified alpha)" if key == "upper" else
            " (= V: no certified omega with a certified alpha)" if b.get(key) is not None else
            " (no certified omega with a certified alpha, and V is no lower bound here: "
            "omega >= 0 is not established by construction)")
        lines.append(f"  {label:<5}  {fmt(b.get(key))}{source}")
    for key in ("upper_estimate", "lower_estimate"):
        if key in b:
            lines.append(f"  {key}  {fmt(b[key])} (ESTIMATE, not a guarantee)")
    if "closed_loop_cost" in b:
        lines.append(f"  J      {fmt(b.get('closed_loop_cost'))}  {_j_note(b, report)}")
    return lines


def text(report: dict[str, Any], *, title: str = "", config: str = "CONFIG",
         backend: str = "", verbose: bool = False) -> str:
    """The readable multi-line summary of a report's JSON form."""
    method = report.get("method")
    what = "cells" if method == "global" else "states"
    head = (f"{title or 'HC(N={N}, Ntilde={Ntilde})'.format(**report)}: {report.get('mode')} "
            f"certification, method {method}, {report.get('n_states')} {what}"
            + (f", backend {backend}" if backend else ""))
    lines = [head] + ([f"config  {config}"] if config != "CONFIG" else [])
    x0 = report.get("x0")
    shifted = (report.get("coordinates") or {}).get("system", "model") != "model"
    lines.append(f"x0      {x0 if x0 is not None else 'none (uniform over X1; no closed loop)'}"
                 + (" (in the coordinates below)" if shifted and x0 is not None else ""))
    coordinates = (report.get("coordinates") or {}).get("statement")
    if coordinates:
        lines.append(f"coordinates: {coordinates}")
    statement = (report.get("evidence") or {}).get("statement")
    if statement:
        lines.append(f"evidence: {statement}")
    certs, foot = _certificate_lines(report, verbose)
    sections = [("assumptions:", _assumption_lines(report, verbose, config)),
                ("certificates:", certs), ("reasons:", foot),
                ("constants:", _constant_lines(report)),
                (f"bounds at x0 = {x0}:", _bound_lines(report))]
    for heading, body in sections:
        if body:
            lines += [heading, *body]
    lines += [f"{f['level']}: {f['message']}" for f in report.get("findings") or []]
    lines += [f"note: {plain(n, verbose)}" for n in report.get("notes") or []]
    return "\n".join(lines)


def html_table(report: dict[str, Any]) -> str:
    """A notebook table: certificate, status, value, method, bound; then the assumptions."""
    esc = html.escape
    rows = []
    reasons, foot = _reasons(report, False)
    for name, cert in (report.get("certificates") or {}).items():
        note = reasons[name]
        rows.append("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in (
            name, cert.get("status", ""), fmt(cert.get("value")), cert.get("method", ""),
            _bound_of(report, name), note)) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in ("certificate", "status", "value", "method",
                                             "bound at x0", "reason"))
    checks = _assumption_rows(report, esc)
    caption = esc(f"HC(N={report.get('N')}, Ntilde={report.get('Ntilde')}): "
                  f"{report.get('mode')}, method {report.get('method')}")
    parts = [f"<table><caption>{caption}</caption><thead><tr>{head}</tr></thead><tbody>"
             + "".join(rows) + "</tbody></table>"]
    if foot:
        parts.append("<p>" + "<br>".join(esc(f.strip()) for f in foot) + "</p>")
    if checks:
        parts.append("<table><thead><tr><th>assumption</th><th>status</th><th>found</th>"
                     f"<th>effect</th><th>fix</th></tr></thead><tbody>{checks}</tbody></table>")
    b = report.get("bounds") or {}
    if b:
        parts.append("<p>" + esc(" | ".join(line.strip() for line in _bound_lines(report)))
                     + "</p>")
    return "\n".join(parts)


def _assumption_rows(report: dict[str, Any], esc: Any) -> str:
    """The notebook rows of the assumptions: statement, status, finding, effect and fix (as the
    text summary: the effect unless the assumption holds, the fix of a failed one)."""
    labels = _labels(report)
    rows = []
    for k, a in (report.get("assumptions") or {}).items():
        status = a.get("status", "")
        effect = a.get("effect") or "" if status != "holds" else ""
        fix = esc(a.get("fix") or "").replace("\n", "<br>")
        rows.append(f"<tr><td>[{labels[k]}] {esc(a.get('statement', ''))}</td><td>{esc(status)}"
                    f"</td><td>{esc(plain(a.get('reason') or ''))}</td><td>{esc(effect)}</td>"
                    f"<td>{fix}</td></tr>")
    return "".join(rows)


#: how a certificate's reason names a failed assumption (set by
#: :func:`hcmpc.certificates.report.assumptions.apply` and :func:`certify`)
MARKERS = {
    "invariance": "X1 is not control invariant under U (Assumption 2 fails)",
    "x0_feasible": "x0 is infeasible (x0_feasible fails)",
    "hard_constraints": "a constraint was relaxed",
}
