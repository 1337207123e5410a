"""The ``README.md`` of an export: what the controller is, what is certified, how to build it.

The certificate numbers are copied from the
:class:`~hcmpc.certificates.report.report.CertificationReport` the caller computed for
the exported pair ``(N, Ntilde)`` (its ``to_dict()``), with each certificate's
status and statement as the report gives them: a value reads as certified only
when the report says ``certified``, and estimates are marked as estimates. The
sets are ``H x <= h`` tables with every number as Python's ``repr`` of the
double (it reproduces the value exactly); every text that is not a number
(the problem's and the states' names, the report's statements) passes
:func:`~hcmpc.export.escape.markdown`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.export.data import ExportData, state_range
from hcmpc.export.escape import markdown as md
from hcmpc.export.status import table as status_table
from hcmpc.export.verify import Verification


@dataclass(frozen=True)
class Problem:
    """What the README says about the exported problem (besides its QP).

    Attributes
    ----------
    sets : sequence of (str, Constraint or None)
        The constraint sets in prediction order (``X1``, ``X2``; the schedule's
        segments), each with what it constrains.
    inputs : Box or Polytope
    states, input_names : sequence of str
        The names of the states and inputs, in the order of ``x`` and ``u``.
    dt : float or None
        The model's sample time.
    """

    sets: Sequence[tuple[str, Any]]
    inputs: Any
    states: Sequence[str]
    input_names: Sequence[str]
    dt: float | None


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return repr(value)
    return md(str(value))


def _num(value: float) -> str:
    return repr(float(value))


def _rows_table(M: np.ndarray, rhs: np.ndarray, names: Sequence[str], rhs_name: str) -> list[str]:
    """A Markdown table of ``M v <= rhs`` with the columns that are not all zero."""
    cols = [j for j in range(M.shape[1]) if np.any(M[:, j] != 0.0)]
    lines = ["| row | " + " | ".join(md(names[j]) for j in cols) + f" | {rhs_name} |",
             "|---" * (len(cols) + 2) + "|"]
    lines += [f"| {i + 1} | " + " | ".join(_num(M[i, j]) for j in cols) + f" | {_num(rhs[i])} |"
              for i in range(M.shape[0])]
    return lines


def _set_text(constraint: Any, states: Sequence[str]) -> list[str]:
    """``constraint`` as the table of its rows ``H x <= h`` (columns all zero left out)."""
    if constraint is None:
        return ["unconstrained"]
    if not getattr(constraint, "is_affine", False):
        parts = getattr(constraint, "parts", None)
        if parts:  # an intersection: each part in turn
            out = [f"the intersection of {len(parts)} sets:"]
            for i, part in enumerate(parts):
                out += ["", f"Part {i + 1}: ", "", *_set_text(part, states)]
            return out
        text = " ".join(repr(constraint).split())  # every field of the set, numbers as repr
        return [f"not affine: `{md(text)}`"]
    rows = constraint.affine_rows()
    if rows.count == 0:
        return ["unconstrained"]
    if not rows.links_previous:
        return ["`H x <= h`, one row per line (a state whose column is missing is not "
                "constrained):", "", *_rows_table(rows.E, rows.e, states, "h")]
    prev = [f"{name} (previous state)" for name in states]
    both = np.hstack([rows.E_prev, rows.E])
    return ["`E_prev x_{j-1} + E x_j <= e` (a CBF condition links the previous predicted "
            "state), one row per line:", "", *_rows_table(both, rows.e, [*prev, *states], "e")]


def _inputs_text(inputs: Any, names: Sequence[str]) -> list[str]:
    if hasattr(inputs, "lower") and hasattr(inputs, "upper"):
        lines = ["| input | lower | upper |", "|---|---|---|"]
        lines += [f"| {md(names[j])} | {_num(inputs.lower[j])} | {_num(inputs.upper[j])} |"
                  for j in range(len(names))]
        return lines
    rows = inputs.affine_rows()
    return ["`H u <= h`:", "", *_rows_table(rows.E, rows.e, names, "h")]


def _order(symbol: str, names: Sequence[str]) -> str:
    """``x[0] = pos, x[1] = vel``, or the indices alone when the names are the defaults."""
    if list(names) == [f"{symbol}[{i}]" for i in range(len(names))]:
        return ", ".join(names) + " (no names given: `[model] states` and `inputs` name them)"
    return ", ".join(f"{symbol}[{i}] = {md(n)}" for i, n in enumerate(names))


def _problem_text(data: ExportData, problem: Problem) -> list[str]:
    order = _order("x", problem.states)
    inputs = _order("u", problem.input_names)
    dt = f"{_num(problem.dt)} s" if problem.dt is not None else "not given (steps only)"
    lines = [f"- states, in the order of `x`: {order}", f"- inputs, in the order of `u`: {inputs}",
             f"- sample time dt: {dt}",
             f"- accepted states: every entry finite and `|x[i]| <= HCMPC_X_MAX` = "
             f"{_num(state_range(data))}", "", "### Input bounds U", "",
             *_inputs_text(problem.inputs, problem.input_names)]
    for label, constraint in problem.sets:
        lines += ["", f"### {md(label)}", "", *_set_text(constraint, problem.states)]
    return lines


def status_codes(nonlinear: bool = False) -> list[str]:
    """The Markdown table of the codes ``hcmpc_step`` returns (:func:`hcmpc.export.status.table`)."""
    lines = ["| code | value | `hcmpc_status_name` | meaning |", "|---|---|---|---|"]
    lines += [f"| `{enum}` | {code} | `{name}` | {md(meaning)} |"
              for enum, code, name, meaning in status_table(nonlinear)]
    return lines


def _certificates(report: dict[str, Any] | None) -> list[str]:
    if report is None:
        return [("No certificate was computed for this export (`hcmpc export` computes them; "
                "from Python pass `report=certify(mpc, ...)` to `hcmpc.export`). Nothing here "
                "is certified.")]
    x0 = f", x0 = {md(report['x0'])}" if report.get("x0") else ""
    lines = [f"Computed by `hcmpc.certificates.certify` for (N, Ntilde) = "
             f"({report['N']}, {report['Ntilde']}), mode {md(report['mode'])}, method "
             f"{md(report['method'])}{x0}.", "",
             "| certificate | value | status | estimate | equation | statement |",
             "|---|---|---|---|---|---|"]
    for name, cert in report["certificates"].items():
        statement = " ".join(str(cert.get("statement") or cert.get("reason") or "").split())
        lines.append(f"| {md(name)} | {_fmt(cert['value'])} | {md(cert['status'])} | "
                     f"{'yes' if cert['estimate'] else 'no'} | {md(cert.get('equation') or '-')} "
                     f"| {md(statement)} |")
    bounds = report.get("bounds") or {}
    if bounds.get("upper") is not None or bounds.get("lower") is not None:
        lines += ["", (f"Bounds on the closed-loop cost J at x0: V/(1 - omega) = "
                  f"{_fmt(bounds.get('lower'))} <= J <= V/alpha = {_fmt(bounds.get('upper'))} "
                  f"(V = {_fmt(bounds.get('value'))}).")]
    lines += ["", "Assumptions:", ""]
    assumptions = report.get("assumptions") or {}
    if not assumptions:
        lines.append("- none checked by this mode (a posteriori certificates hold along the "
                     "closed loop they were read from)")
    for name, item in assumptions.items():
        if isinstance(item, dict):
            verdict = item.get("invariant", item.get("status"))
            reason = " ".join(str(item.get("reason", "")).split())
            lines.append(f"- {md(name)}: {_fmt(verdict)}: {md(reason)}")
        else:
            lines.append(f"- {md(name)}: {_fmt(item)}")
    for finding in report.get("findings") or []:
        lines.append(f"- finding ({md(finding['level'])}): "
                     f"{md(' '.join(str(finding['message']).split()))}")
    return lines


def _verification(result: Verification | None) -> list[str]:
    if result is None:
        return ["Not verified at export time (`--no-verify`, `verify_export=False`)."]
    verdict = "passed" if result.passed else "FAILED"
    compared = any(c.iteration_mismatches is not None for c in result.checks)
    iters = ((" most C iterations | steps with other iterations than Python |", "---|---|")
             if compared else ("", ""))
    lines = [(f"Verification {verdict}: the closed loop in C and in Python (backend "
             f"{md(result.backend)}) from each x0; inputs equal to "
             f"{result.to_dict()['tolerance']:g} (absolute, scaled by max(1, |u|)), values to "
             "the same relative tolerance, statuses equal."), "",
             "| x0 | steps | Python | C | input error | value error |" + iters[0],
             "|---|---|---|---|---|---|" + iters[1]]
    for c in result.checks:
        x0 = ", ".join(_num(v) for v in c.x0)
        mism = "-" if c.iteration_mismatches is None else c.iteration_mismatches
        extra = "" if not compared else f" {c.iterations} | {mism} |"
        lines.append(f"| {x0} | {c.steps} | {md(c.python_status)} | {md(c.c_status)} | "
                     f"{c.input_error:.2e} | {c.value_error:.2e} |{extra}")
    return lines


#: how to build the library and link a program with it (also in *Deploying*)
BUILD = ("```sh\nmake            # libhcmpc_controller.a and libhcmpc_controller.so\n"
         "make check      # replays the verification's reference states on this machine\n"
         "cc -std=c99 -O2 -I. main.c libhcmpc_controller.a -lm -o main   # your program\n"
         "```\n\nWithout make: `cc -std=c99 -O2 -c hcmpc_controller.c hcmpc_ldp.c && ar rcs "
         "libhcmpc_controller.a hcmpc_controller.o hcmpc_ldp.o`. The link line needs `-lm` "
         "(`sqrt`, `fabs`, `isfinite`).")
#: the smallest call
CALL = ("```c\n#include \"hcmpc_controller.h\"\n\ndouble x[HCMPC_NX] = {0}, u[HCMPC_NU];\n"
        "hcmpc_info info;\nif (hcmpc_step(x, u, &info) != HCMPC_OPTIMAL) {\n"
        "    /* refused: hcmpc_status_name(info.status); u was not written */\n}\n```")


def readme(data: ExportData, *, title: str, hashes: dict[str, str], problem: Problem,
           report: dict[str, Any] | None, verification: Verification | None) -> str:
    """The README text (see the module docstring)."""
    hash_lines = [f"- {md(name)}: {md(value)}" for name, value in hashes.items()]
    body = [
        f"# {md(title)}", "",
        "A self-contained C99 HC-MPC controller written by `hcmpc export` (needs only libm).",
        "", f"- problem: {md(data.problem)}; nx = {data.nx}, nu = {data.nu}",
        (f"- QP: {data.nz} variables, {data.m} rows (condensed, "
        f"{'pre-stabilised u = Kx + v' if data.prestabilised else 'v = u'}), solved by the "
        "dual active-set method of `hcmpc_ldp.c` (exact KKT point of its final working set)"),
        *hash_lines, "", "## Build and call", "", BUILD, "", CALL, "",
        "## Status codes", "", "`hcmpc_step` returns one of (also in `info.status`):", "",
        *status_codes(), "",
        "## Problem", "", *_problem_text(data, problem), "",
        "## Certificates", "", *_certificates(report), "",
        "## Verification", "", *_verification(verification), "",
        ("The certificates are about the exact minimiser of the QP; the exported solver "
        "returns it to round-off, which the verification measures against the Python "
        "controller. Re-verify on the target by running the same closed loops there (see "
        "the hcmpc documentation, *Deploying*)."), ""]
    return "\n".join(body)
