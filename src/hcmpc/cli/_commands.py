"""``hcmpc certify`` and ``hcmpc reproduce`` (``hcmpc bench`` is :mod:`hcmpc.cli._bench`).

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

from hcmpc.cli._bench import cmd_bench  # noqa: F401 - main imports it from here too
from hcmpc.cli._flags import check_backends, execution_of, field_for, flags_named, load
from hcmpc.cli._output import Saved, dumps, finalize, fmt, save_json
from hcmpc.cli._progress import Reporter
from hcmpc.cli._simulate import (
    certify_options,
    check_run_outputs,
    outputs_of,
    overrides_from,
    require_x0,
)
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted, mark_partial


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


def certify_summary(payload: dict[str, Any], verbose: bool = False) -> str:
    """Readable certificate report (:func:`hcmpc.certificates.report.render.text`)."""
    if not isinstance(payload.get("certificates"), dict):
        return "\n".join(readable(payload))
    text = lazy("hcmpc.certificates.report.render", "text", "hcmpc certify")
    return text(payload, title=payload.get("problem", ""), config=str(payload.get("config")),
                backend=payload.get("backend", ""), verbose=verbose)


def _with_config(payload: dict[str, Any]) -> dict[str, Any]:
    """The report's fixes with the config's path in place of ``CONFIG``."""
    for check in (payload.get("assumptions") or {}).values():
        if isinstance(check, dict) and check.get("fix"):
            check["fix"] = check["fix"].replace("CONFIG", str(payload["config"]))
    return payload


def cmd_certify(args: argparse.Namespace) -> int:
    overrides = overrides_from(args, "certify")
    with Reporter("certify") as progress:
        progress.stage("loading the config")
        cfg = load(args, overrides)
        return _certify_run(args, cfg, overrides, progress)


def _certify_run(args: argparse.Namespace, cfg: Any, overrides: dict[str, Any],
                 progress: Reporter) -> int:
    if cfg.problem is None:
        raise ConfigError(
            "schedule", "certificates are stated for the two-horizon HC-MPC problem ([horizon] N, "
            "Ntilde); this config uses a K-segment [[schedule]]",
        )
    x0 = cfg.simulation.x0
    if cfg.certify.mode == "a-posteriori":
        with flags_named(overrides):
            x0 = require_x0(cfg)
    if x0 is not None and not cfg.problem.X1.contains(x0):
        raise ConfigError(
            field_for("x0", overrides),
            f"x0 = {x0.tolist()} lies outside X1 (violation {cfg.problem.X1.violation(x0):.3g}); the "
            "certificates assume x0 in X1 (Assumption 2); choose x0 inside X1",
        )
    certify = lazy("hcmpc.certificates", "certify", "hcmpc certify")
    check_run_outputs(cfg, outputs_of(args))  # --checkpoint included
    if getattr(args, "plot", None) and cfg.problem.nx > 2 and cfg.certify.mode != "a-posteriori":
        # refused before the work, not after; the a posteriori figure has no such limit
        raise ConfigError("--plot", "the certificate figure is drawn for 1-D and 2-D models; "
                          f"this one has nx = {cfg.problem.nx} (--mode a-posteriori draws the "
                          "alphas along the closed loop in any dimension)")
    check_backends(cfg, overrides, aux=True)
    progress.stage("building the solvers")
    mpc = cfg.run.controller()
    options = certify_options(cfg)
    progress.stage(f"certifying ({options.mode}, method {options.method})")
    try:
        with flags_named(overrides), execution_of(args, "certify") as execution:
            report = certify(mpc, options, x0=x0, progress=progress.fraction,
                             execution=execution, **cfg.loop())
    except KeyboardInterrupt as err:
        progress.close()
        with deferred_signals(raise_after=False):
            return _certify_interrupted(args, cfg, mpc, interrupted(err))
    progress.close()
    with deferred_signals():  # a signal while the report is written must not lose it
        return _certify_report(args, cfg, mpc, report)


def _certify_report(args: argparse.Namespace, cfg: Any, mpc: Any, report: Any) -> int:
    """Print and write a finished certificate report; the exit code."""
    # the report names the backends that solved (a posteriori possibly not mpc.backend)
    payload = _with_config(finalize({"command": "certify", "config": cfg.source,
                                     "problem": cfg.ocp.name, **report.to_dict(),
                                     "settings": cfg.run.settings_dict()}))
    saved = save_json(args.out, payload, "report") if args.out else Saved(None)
    print(dumps(payload) if args.json else
          certify_summary(payload, verbose=getattr(args, "verbose", False)))
    code = 0 if report.ok else 1
    if saved.note:
        print(f"hcmpc: {'error' if saved.failed else 'warning'}: {saved.note}", file=sys.stderr)
        code = code or int(saved.failed)
    if not report.ok:
        print("hcmpc: error: the report has error-level findings (see above)", file=sys.stderr)
    if getattr(args, "plot", None):
        from hcmpc.cli._figures import plot_certificate

        code = plot_certificate(args.plot, mpc, report, cfg.state_names) or code
    return code


def _certify_interrupted(args: argparse.Namespace, cfg: Any, mpc: Any, stop: Interrupted) -> int:
    """Keep what an interrupted certification computed: its closed loop, marked partial."""
    from hcmpc.cli._simulate import result_payload

    part = stop.partial
    run = getattr(part, "closed_loop", None)
    ran = mpc.certifying() if cfg.certify.mode == "a-posteriori" else mpc  # what solved
    payload: dict[str, Any] = {"command": "certify", "config": cfg.source,
                               "problem": cfg.ocp.name, "backend": ran.backend,
                               "solved_by": ran.solved_by(),
                               "mode": cfg.certify.mode, "N": cfg.N, "Ntilde": cfg.Ntilde}
    if hasattr(part, "certificates"):  # a global certification: the units finished
        payload.update(part.to_dict())
        details = part.evidence_details
        done = (f"{details.get('units_done')} of {details.get('units')} work units (bounds "
                "over X1 only where a group finished; the same --checkpoint continues)")
        run = None
    elif run is not None:
        payload["closed_loop"] = result_payload(cfg, run, ran.backend, cfg.simulation.steps,
                                                None)
    if not hasattr(part, "certificates"):
        done = part.describe() if hasattr(part, "describe") else "nothing"
    payload["settings"] = cfg.run.settings_dict()
    payload = mark_partial(finalize(payload), stop, done)
    saved = save_json(args.out, payload, "certify") if args.out else Saved(None)
    where = saved.path
    print(dumps(payload) if args.json else
          f"certification interrupted by {stop.signal_name}; computed: {done}")
    if saved.note:
        print(f"hcmpc: {'error' if saved.failed else 'warning'}: {saved.note}", file=sys.stderr)
    print(f"hcmpc: interrupted by {stop.signal_name}: partial data ({done})"
          + (f" written to {where}" if where is not None else ""), file=sys.stderr)
    return stop.exit_code


#: keys of a reproduce summary shown in the readable output
_REPRODUCE_KEYS = ("name", "out_dir", "fast", "runtime_s", "matched", "compared", "checks_hold",
                   "files")


def _shown(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary keys shown; ``matched``/``compared`` are n/a when nothing was compared."""
    shown = {k: summary[k] for k in _REPRODUCE_KEYS if k in summary}
    if isinstance(shown.get("files"), list):  # the names, not "[7 values]"
        shown["files"] = ", ".join(Path(str(f)).name for f in shown["files"])
    if shown.get("compared") == 0:
        # only the double integrator and the quadrotor, whose parameters the paper omits
        why = ("n/a (no number of the paper compared: the paper does not give this example's "
               "parameters; see report.md)")
        shown["matched"] = why
        shown.pop("compared")
    return shown


def _reproduce_lines(summary: dict[str, Any]) -> list[str]:
    lines = readable(_shown(summary))
    for part in (summary.get("parts") or {}).values():
        if isinstance(part, dict):
            lines.append(f"{part.get('name', '')}:")
            lines += readable({k: v for k, v in _shown(part).items() if k != "name"}, 1)
    return lines


def _checks_fail(summary: dict[str, Any]) -> list[str]:
    parts = summary.get("parts") or {summary.get("name", "result"): summary}
    return [str(name) for name, part in parts.items()
            if isinstance(part, dict) and part.get("checks_hold") is False]


def cmd_reproduce(args: argparse.Namespace) -> int:
    run = lazy("hcmpc.reproduce", "run", "hcmpc reproduce")
    out_dir = Path(args.out) if args.out is not None else None
    with Reporter(f"reproduce {args.name}") as progress:
        result = run(args.name, out_dir, args.fast, progress=progress.fraction)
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
