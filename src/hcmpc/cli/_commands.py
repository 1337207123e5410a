"""``hcmpc certify``, ``hcmpc reproduce`` and ``hcmpc bench``.

Each imports its implementation lazily, so that the CLI works (and reports
clearly) in an installation where that part is missing.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hcmpc.cli._output import (
    ProgressBar,
    check_out_path,
    dumps,
    finalize,
    fmt,
    save_json,
    write_json,
)
from hcmpc.cli._simulate import certify_options, overrides_from, parse_floats, require_x0
from hcmpc.config import load_config
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, interrupted, mark_partial


def lazy(module: str, attr: str, feature: str) -> Callable[..., Any]:
    """``module.attr``, or an :class:`HCMPCError` saying what is missing."""
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as err:
        missing = err.name or ""
        if missing and (module == missing or module.startswith(missing + ".")):
            raise HCMPCError(f"{feature} is not available in this installation ({module} is missing)") from err
        raise HCMPCError(
            f"{feature} needs the package {missing!r}, which is not installed ({err})"
        ) from err
    fun = getattr(mod, attr, None)
    if not callable(fun):
        raise HCMPCError(f"{feature} is not available in this installation ({module}.{attr} is missing)")
    return fun


def readable(value: Any, indent: int = 0) -> list[str]:
    """Readable lines of a JSON-ready dict (long arrays are summarised)."""
    pad = "  " * indent
    lines: list[str] = []
    if not isinstance(value, dict):
        return [pad + fmt(value)]
    width = max((len(str(k)) for k in value), default=0)
    for key, item in value.items():
        if isinstance(item, dict):
            lines.append(f"{pad}{key}:")
            lines += readable(item, indent + 1)
        elif isinstance(item, list) and len(item) > 6:
            lines.append(f"{pad}{key!s:<{width}}  [{len(item)} values]")
        elif isinstance(item, list):
            lines.append(f"{pad}{key!s:<{width}}  [{', '.join(fmt(v, 6) for v in item)}]")
        else:
            lines.append(f"{pad}{key!s:<{width}}  {fmt(item, 10)}")
    return lines


def _verdict(cert: dict[str, Any]) -> str:
    status = cert.get("status") or ("certified" if cert.get("admissible") else "not certified")
    if status == "estimate":
        return "ESTIMATE (not a guarantee)"
    if status == "certified":
        gap = cert.get("gap")
        return "certified" + (f" (attained {fmt(cert.get('witness_value'), 10)}, gap {gap:.2g})"
                              if cert.get("method") == "global" and gap else "")
    return status + (f": {cert['reason']}" if cert.get("reason") else "")


def certify_summary(payload: dict[str, Any]) -> str:
    """Readable certificate report: one line per certificate, then constants, bounds, findings."""
    report = payload
    if not isinstance(report.get("certificates"), dict):
        return "\n".join(readable(payload))
    certs: dict[str, Any] = report["certificates"]
    head = (f"{payload['problem']}: mode {report.get('mode')}, method {report.get('method')}, "
            f"{report.get('n_states')} {'cells' if report.get('method') == 'global' else 'states'}"
            f", backend {payload['backend']}")
    lines = [f"config  {payload['config']}", head]
    evidence = report.get("evidence") or {}
    if evidence.get("statement"):
        lines.append(f"evidence: {evidence['statement']}")
    invariance = (report.get("assumptions") or {}).get("invariance")
    if invariance:
        verdict = {True: "holds", False: "FAILS", None: "not decided"}[invariance.get("invariant")]
        lines.append(f"Assumption 2 (X1 control invariant): {verdict}: {invariance.get('reason')}")
    lines.append("certificates:")
    width = max((len(k) for k in certs), default=0)
    for name, cert in certs.items():
        extra = f"  ({cert['equation']})" if cert.get("equation") else ""
        lines.append(f"  {name:<{width}}  {fmt(cert.get('value'), 10):<16} {_verdict(cert)}"
                     f"{extra}")
    rest = {k: v for k, v in report.items() if k in ("constants", "bounds") and v}
    if report.get("x0") is not None:
        lines.append(f"bounds at x0 = {report['x0']}:")
    lines += readable(rest)
    for finding in report.get("findings") or []:
        lines.append(f"{finding['level']}: {finding['message']}")
    for note in report.get("notes") or []:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def cmd_certify(args: argparse.Namespace) -> int:
    overrides = overrides_from(args)
    overrides["certify"] = {
        "mode": args.mode, "method": args.method,
        "sigma": (args.sigma if args.sigma in (None, "auto") else parse_floats("--sigma", args.sigma)),
        "delta": args.delta, "holdability_c": args.holdability_c, "epsilon": args.epsilon,
        "tolerance": args.tolerance, "time_limit": args.time_limit, "samples": args.samples,
        "confidence": args.confidence, "threshold": args.threshold, "discard": args.discard,
        "baseline": False if args.no_baseline else None,
    }
    cfg = load_config(args.config, overrides)
    if cfg.problem is None:
        raise ConfigError(
            "schedule", "certificates are stated for the two-horizon HC-MPC problem ([horizon] N, "
            "Ntilde); this config uses a K-segment [[schedule]]",
        )
    x0 = cfg.simulation.x0
    if cfg.certify.mode == "a-posteriori":
        x0 = require_x0(cfg)
    if x0 is not None and not cfg.problem.X1.contains(x0):
        raise ConfigError(
            "simulation.x0",
            f"x0 = {x0.tolist()} lies outside X1 (violation {cfg.problem.X1.violation(x0):.3g}); the "
            "certificates assume x0 in X1 (Assumption 2); choose x0 inside X1",
        )
    certify = lazy("hcmpc.certificates", "certify", "hcmpc certify")
    check_out_path(args.out, {"config file": cfg.source})
    mpc = cfg.controller()
    try:
        report = certify(mpc, certify_options(cfg), x0=x0)
    except KeyboardInterrupt as err:
        return _certify_interrupted(args, cfg, mpc, interrupted(err))
    payload = finalize({"command": "certify", "config": cfg.source, "problem": cfg.ocp.name,
                        "backend": mpc.backend, **report.to_dict()})
    print(dumps(payload) if args.json else certify_summary(payload))
    code = 0 if report.ok else 1
    if args.out:
        try:
            write_json(args.out, payload)
        except HCMPCError as err:
            print(f"hcmpc: error: {' '.join(str(err).split())}; the report was printed above",
                  file=sys.stderr)
            code = code or 1
    if not report.ok:
        print("hcmpc: error: the report has error-level findings (see above)", file=sys.stderr)
    return code


def _certify_interrupted(args: argparse.Namespace, cfg: Any, mpc: Any, stop: Interrupted) -> int:
    """Keep what an interrupted certification computed: its closed loop, marked partial."""
    from hcmpc.cli._simulate import result_payload

    part = stop.partial
    run = getattr(part, "closed_loop", None)
    payload: dict[str, Any] = {"command": "certify", "config": cfg.source,
                               "problem": cfg.ocp.name, "backend": mpc.backend,
                               "mode": cfg.certify.mode, "N": cfg.N, "Ntilde": cfg.Ntilde}
    if run is not None:
        payload["closed_loop"] = result_payload(cfg, run, mpc.backend, cfg.simulation.steps,
                                                None)
    done = part.describe() if hasattr(part, "describe") else "nothing"
    payload = mark_partial(finalize(payload), stop, done)
    where, note = save_json(args.out, payload, "certify") if args.out else (None, "")
    print(dumps(payload) if args.json else
          f"certification interrupted by {stop.signal_name}; computed: {done}")
    if note:
        print(f"hcmpc: warning: {note}", file=sys.stderr)
    print(f"hcmpc: interrupted by {stop.signal_name}: partial data ({done})"
          + (f" written to {where}" if where is not None else ""), file=sys.stderr)
    return stop.exit_code


#: keys of a reproduce summary shown in the readable output
_REPRODUCE_KEYS = ("name", "out_dir", "fast", "runtime_s", "matched", "compared", "checks_hold",
                   "files")


def _reproduce_lines(summary: dict[str, Any]) -> list[str]:
    shown = {k: summary[k] for k in _REPRODUCE_KEYS if k in summary}
    lines = readable(shown)
    for part in (summary.get("parts") or {}).values():
        if isinstance(part, dict):
            lines.append(f"{part.get('name', '')}:")
            lines += readable({k: part[k] for k in _REPRODUCE_KEYS if k in part and k != "name"}, 1)
    return lines


def _checks_fail(summary: dict[str, Any]) -> list[str]:
    parts = summary.get("parts") or {summary.get("name", "result"): summary}
    return [str(name) for name, part in parts.items()
            if isinstance(part, dict) and part.get("checks_hold") is False]


def cmd_reproduce(args: argparse.Namespace) -> int:
    run = lazy("hcmpc.reproduce", "run", "hcmpc reproduce")
    out_dir = Path(args.out) if args.out is not None else None
    bar = ProgressBar(f"reproduce {args.name}")
    try:
        result = run(args.name, out_dir, args.fast, progress=bar)
    finally:
        bar.close()
    payload = finalize({"command": "reproduce", "result": result})
    summary = payload["result"]
    if args.json:
        print(dumps(payload))
    elif isinstance(summary, dict):
        print("\n".join(_reproduce_lines(summary)))
    elif summary is not None:
        print(fmt(summary))
    failing = _checks_fail(summary) if isinstance(summary, dict) else []
    if failing:
        print(f"hcmpc: error: structural checks of the paper do not all hold for "
              f"{', '.join(failing)}; see the report.md files", file=sys.stderr)
        return 1
    return 0


#: columns of the readable bench table, when the results have them
BENCH_COLUMNS = ("median_ms", "mean_ms", "p95_ms", "max_ms", "step0_ms", "closed_loop_cost",
                 "max_violation", "mean_iterations", "build_s")


def bench_table(result: dict[str, Any]) -> str:
    rows = result.get("results")
    if not isinstance(rows, dict) or not rows:
        return "\n".join(readable(result))
    cols = [c for c in BENCH_COLUMNS if any(isinstance(r, dict) and c in r for r in rows.values())]
    head = ["method", *cols]
    body = []
    for name, r in rows.items():
        r = r if isinstance(r, dict) else {}
        cells = [str(name), *(fmt(r.get(c), 5) for c in cols)]
        if r.get("error"):
            cells.append(f"error: {' '.join(str(r['error']).split())}")
        body.append(cells)
    widths = [max([len(h), *(len(b[i]) for b in body)]) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(head, widths)))]
    for b in body:
        cells = [c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(b, widths))]
        lines.append("  ".join([*cells, *b[len(widths):]]))
    title = f"benchmark {result.get('benchmark', '')}"
    if result.get("primary_variant"):
        title += f" (variant {result['primary_variant']})"
    return "\n".join([title, *lines])


def cmd_bench(args: argparse.Namespace) -> int:
    run = lazy("hcmpc.bench", "run", "hcmpc bench")
    kwargs: dict[str, Any] = {"steps": args.steps}
    if args.repeat is not None:
        kwargs["repeat"] = args.repeat
    if args.backends is not None:
        kwargs["backends"] = [b.strip() for b in args.backends.split(",") if b.strip()]
    result = run(args.name, **kwargs)
    payload = finalize({"command": "bench", "name": args.name, "result": result})
    if args.json:
        print(dumps(payload))
    elif isinstance(payload["result"], dict):
        print(bench_table(payload["result"]))
    else:
        print(fmt(payload["result"]))
    return 0
