"""``hcmpc simulate`` (``hcmpc sweep`` is in :mod:`hcmpc.cli._sweep`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.checks import InvarianceCheck, check_control_invariance
from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli._fieldflags import parse_floats  # noqa: F401 - imported from here by other commands
from hcmpc.cli._output import Saved, check_outputs, dumps, finalize, fmt, save_json
from hcmpc.closed_loop import ClosedLoopResult, simulate
from hcmpc.config import Config
from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted, mark_partial
from hcmpc.limits import check_steps
from hcmpc.cli._setpoints import run_schedule, segment_lines, switches
from hcmpc.tracking import coordinates_dict, coordinates_of, simulate_tracking

#: where partial results go when ``--out`` is not given
DEFAULT_PARTIAL = Path("hcmpc-results") / "simulate-partial.json"


def overrides_from(args: argparse.Namespace, command: str = "simulate") -> dict[str, dict[str, Any]]:
    """Command-line values that replace the file's (the declared flags of ``command``)."""
    return flag_overrides(args, command)


def warn(message: str) -> None:
    print(f"hcmpc: warning: {' '.join(message.split())}", file=sys.stderr)


def invariance_of(cfg: Config) -> InvarianceCheck:
    """Assumption 2 check; prints a warning line when X1 is shown not to be invariant."""
    if cfg.problem is not None:
        check = check_control_invariance(cfg.problem)
    else:
        check = check_control_invariance(cfg.ocp)
    if check.invariant is False:
        warn(f"X1 is not control invariant for U (Assumption 2): {check.reason}")
    return check


def require_x0(cfg: Config) -> np.ndarray:
    if cfg.simulation.x0 is None:
        raise ConfigError(
            "simulation.x0", "missing initial state: give [simulation] x0 = [...] or --x0 a,b,..."
        )
    return cfg.simulation.x0


def result_payload(cfg: Config, res: ClosedLoopResult, backend: str, steps_requested: int,
                   invariance: InvarianceCheck | None) -> dict[str, Any]:
    """The JSON object of one closed loop (also the partial data of a failed one)."""
    reasons: dict[str, str] = {}
    value_initial: float | None = res.value_initial if res.values.size else None
    if value_initial is None:
        reasons["value_initial"] = (
            f"not computed: the solve at x0 failed ({res.status})"
        )
    cost: float | None = res.closed_loop_cost
    if res.steps == 0:
        cost = None
        reasons["closed_loop_cost"] = f"not computed: no closed-loop step completed ({res.status})"
    payload: dict[str, Any] = {
        "command": "simulate",
        "config": cfg.source,
        "problem": cfg.ocp.name,
        "model_kind": cfg.model_kind,
        "N": cfg.N,
        "Ntilde": cfg.Ntilde,
        "backend": backend,
        "status": res.status,
        "success": res.success,
        "message": res.message,
        "x0": res.states[0],
        "dt": res.dt,
        "steps": res.steps,
        "steps_requested": steps_requested,
        "value_initial": value_initial,
        "closed_loop_cost": cost,
        "converged_step": res.converged_step,
        "truncated": res.truncated,
        "residual_norm": res.residual_norm,
        "tol": res.tol,
        "solve_time_ms": res.solve_time_stats(),
        "step_time_ms": res.step_time_stats(),
        "constraint_violation_max": res.constraint_violation_max,
        "slack_max": res.slack_max,
        "conditions": res.conditions,
        "violation_max": res.violation_max(),
        "raw_status": res.raw_status,
        "raw_status_counts": [{"raw_status": k, "count": v}
                              for k, v in res.raw_status_counts.items()],
        "failed_step": res.failed_step,
        "failed_state": res.failed_state,
        "states": res.states,
        "inputs": res.inputs,
        "stage_costs": res.stage_costs,
        "values": res.values,
        "iterations": res.iterations,
        "constraint_violation": res.constraint_violation,
        "slacks": res.slacks,
        "measured_states": res.measured_states,
        "disturbances": res.disturbances,
        "violation_X1": res.violation_X1,
        "violation_X2": res.violation_X2,
        "violation_U": res.violation_U,
        "invariance": invariance.to_dict() if invariance is not None else None,
        "coordinates": coordinates_dict(cfg.problem),
        "settings": cfg.run.settings_dict(),
    }
    if cfg.Ntilde is None:
        reasons["Ntilde"] = "not defined: the config uses a K-segment [[schedule]]"
    return finalize(payload, reasons)


def _stats(t: dict[str, float]) -> str:
    return f"mean {t['mean']:.4g}, median {t['median']:.4g}, max {t['max']:.4g}"


def summary(payload: dict[str, Any]) -> str:
    """Readable summary of :func:`result_payload`."""
    N, Nt = payload["N"], payload["Ntilde"]
    value_label = f"V_{N}^{Nt}(x0)" if Nt is not None else f"V_{N}(x0)"
    t = payload["solve_time_ms"]
    coords = payload["coordinates"]
    error = ("||x_k||" if coords["x_s"] is None else "||x_k - x_s||" if coords["S"] is None
             else "||(x_k - x_s, u_{k-1} - u_s)||")
    final = error.replace("_k", "_K").replace("{k-1}", "{K-1}")
    if payload["converged_step"] is not None:
        conv = f"converged: {error} <= {payload['tol']:g} from step {payload['converged_step']}"
    elif payload["closed_loop_cost"] is None:
        conv = "no step completed"
    elif not payload["success"]:
        conv = f"partial sum over {payload['steps']} steps: the run stopped"
    else:
        conv = f"truncated: {final} = {fmt(payload['residual_norm'], 4)} > {payload['tol']:g}"
    status = payload["status"]
    if payload["success"] or payload["failed_step"] is None:  # e.g. interrupted between steps
        status += f" after {payload['steps']} steps"
    else:
        status += f" at step {payload['failed_step']} (after {payload['steps']} steps)"
    lines = [
        f"config                  {payload['config']}",
        f"problem                 {payload['problem']}   backend {payload['backend']}",
        f"x0                      {payload['x0']}",
        f"coordinates             {payload['coordinates']['statement']}",
        f"status                  {status}",
        f"{value_label:<24}{fmt(payload['value_initial'], 13)}",
        f"closed-loop cost J      {fmt(payload['closed_loop_cost'], 13)}   ({conv})",
        f"solver's own time [ms]  {_stats(t)} (the backend's solve)",
        f"step wall time [ms]     {_stats(payload['step_time_ms'])} (shift + solve call: size "
        "a real-time loop with its max)",
        f"max X1 violation        {fmt(payload['constraint_violation_max'], 4)}",
        f"largest slack           {fmt(payload['slack_max'], 4)} (soft sets; 0: nothing "
        "was relaxed)",
    ]
    if payload.get("conditions", "nominal") != "nominal":
        worst = payload["violation_max"]
        lines += [f"loop                    {payload['conditions']}",
                  "true-state violations   " + ", ".join(f"{k} {fmt(v, 4)}"
                                                         for k, v in worst.items())]
    if payload["message"]:
        lines.append(f"message                 {payload['message']}")
    return "\n".join(lines + segment_lines(payload.get("segments") or []))


def run_closed_loop(cfg: Config, controller: HCMPC | MPC,
                    progress: Any = None) -> ClosedLoopResult:
    """The closed loop of the config's ``[simulation]`` settings from its ``x0``, on its
    ``[plant]`` with its ``[disturbance]`` and ``[measurement]``, in true coordinates (a
    ``[target]`` or ``[cost] S`` config runs in its own: :mod:`hcmpc.tracking`)."""
    x0 = require_x0(cfg)
    sim = cfg.simulation
    given = {"tol": sim.tol, "warm_start": sim.warm_start, "progress": progress,
             "stop_at_convergence": sim.stop_at_convergence, "output": True, **cfg.loop()}
    coords = coordinates_of(cfg.problem)
    if coords is None:
        return simulate(controller, x0, sim.steps, **given)  # type: ignore[arg-type]
    return simulate_tracking(controller, coords.states_out(x0), sim.steps,  # type: ignore[arg-type]
                             u_prev=coords.previous_input(x0), **given)


def true_x0(cfg: Config) -> np.ndarray:
    """The initial state as written (``[simulation] x0`` is in the problem's coordinates)."""
    coords = coordinates_of(cfg.problem)
    x0 = require_x0(cfg)
    return x0 if coords is None else coords.states_out(x0)


def config_inputs(cfg: Config) -> dict[str, str | Path]:
    """The files a command reads (``--out`` must not be one of them)."""
    return {"config file": cfg.source} if cfg.source != "<dict>" else {}


def code_dirs(cfg: Config) -> list[Path]:
    """Folders the config's code references may load modules from (no output goes there)."""
    from hcmpc.config._imports import current_policy

    own = [Path(cfg.source).resolve().parent] if cfg.source != "<dict>" else []
    return own + list(current_policy().code_dirs)


def check_run_outputs(cfg: Config, outputs: dict[str, Any],
                      extra: dict[str, str | Path] | None = None) -> None:
    """:func:`~hcmpc.cli._output.check_outputs` against the config, its code and ``extra``."""
    check_outputs(outputs, {**config_inputs(cfg), **(extra or {})}, code_dirs(cfg))


#: the arguments whose value is a file the command writes (``--out``, ``--plot``,
#: ``--checkpoint``): each command checks all of them against its inputs, its code folders and
#: one another, from this one list (:func:`outputs_of`)
OUTPUT_DESTS = ("out", "plot", "checkpoint")


def outputs_of(args: argparse.Namespace, **given: Any) -> dict[str, Any]:
    """``{flag: path}`` of every output argument ``args`` has (:data:`OUTPUT_DESTS`).

    ``given`` replaces the value of a destination (a default file the command writes
    without the flag: ``out=default``).
    """
    values = {dest: getattr(args, dest, None) for dest in OUTPUT_DESTS}
    values.update(given)
    return {f"--{dest}": value for dest, value in values.items() if value is not None}


def source_inputs(source: str) -> tuple[dict[str, str | Path], list[Path]]:
    """The inputs and code folders of a command given a config by name or path (``bench``).

    A built-in name is no file of the user's; a path is the config file, and its folder
    and the ``--code-dir`` folders hold the modules its code references load.
    """
    from hcmpc.config._imports import current_policy

    path = Path(source).expanduser()
    if not path.is_file():
        return {}, list(current_policy().code_dirs)
    return {"config file": path}, [path.resolve().parent, *current_policy().code_dirs]


def cmd_simulate(args: argparse.Namespace) -> int:
    from hcmpc.cli._flags import check_backends, flags_named, load
    from hcmpc.cli._progress import Reporter

    overrides = overrides_from(args)
    with Reporter("simulate") as progress:
        progress.stage("loading the config")
        cfg = load(args, overrides)
        check_run_outputs(cfg, outputs_of(args))
        with flags_named(overrides):
            require_x0(cfg)
            if not cfg.simulation.stop_at_convergence:  # every step runs and is written
                check_steps(cfg.simulation.steps, cfg.ocp.nx, cfg.ocp.nu,  # type: ignore[arg-type]
                            output=True, field="steps")
        check_backends(cfg, overrides)
        invariance = invariance_of(cfg)
        progress.stage("building the solver")
        controller = cfg.run.controller()
        stop: Interrupted | None = None
        segments: list[dict[str, Any]] | None = None
        try:
            with flags_named(overrides):
                if switches(cfg):  # [[target.switch]]: a setpoint schedule
                    progress.stage("closed loop, one segment per target")
                    res, segments = run_schedule(cfg, true_x0(cfg))
                else:
                    res = run_closed_loop(cfg, controller,
                                          progress.steps("closed loop", cfg.simulation.steps))
        except KeyboardInterrupt as err:
            stop = interrupted(err)
            if not isinstance(stop.partial, ClosedLoopResult):
                raise stop from None
            res = stop.partial
    # a second signal while the result is written and printed must not lose it
    with deferred_signals(raise_after=stop is None):
        return _finish(args, cfg, controller, res, stop, invariance, segments)


def _finish(args: argparse.Namespace, cfg: Config, controller: HCMPC | MPC,
            res: ClosedLoopResult, stop: Interrupted | None,
            invariance: InvarianceCheck | None, segments: list[dict[str, Any]] | None) -> int:
    """Write, print and report the closed loop of ``hcmpc simulate``; the exit code."""
    payload = result_payload(cfg, res, controller.backend, cfg.simulation.steps, invariance)
    if segments is not None:
        payload["segments"] = segments
    payload["solved_by"] = controller.solved_by()  # with any backend a solver fell back to
    payload = mark_partial(payload, stop, f"{res.steps} of {cfg.simulation.steps} steps")
    out = Path(args.out) if args.out else None
    fallback = (not res.success) and out is None
    if fallback:
        out = DEFAULT_PARTIAL
    saved_to = save_json(out, payload) if out is not None else Saved(None)
    where = saved_to.path
    print(dumps(payload) if args.json else summary(payload))
    if saved_to.note:
        print(f"hcmpc: {'error' if saved_to.failed else 'warning'}: {saved_to.note}",
              file=sys.stderr)
    saved = f"written to {where}" if where is not None else "not saved"
    if fallback and where is not None:
        saved += " (no --out given: a failed run always keeps its data; --out FILE chooses where)"
    plot_code = 0
    if getattr(args, "plot", None) and res.steps > 0:
        from hcmpc.cli._figures import plot_closed_loop

        plot_code = plot_closed_loop(args.plot, cfg, controller, res)
    if stop is not None:
        print(f"hcmpc: interrupted by {stop.signal_name}: partial data ({res.steps} completed "
              f"steps) {saved}", file=sys.stderr)
        return stop.exit_code
    if not res.success:
        print(
            f"hcmpc: error: closed loop stopped: {' '.join(res.message.split())}; partial data "
            f"({res.steps} completed steps) {saved}",
            file=sys.stderr,
        )
        return 1
    return plot_code or (1 if saved_to.failed else 0)


def certify_options(cfg: Config) -> Any:
    """The config's ``[certify]`` options, with the closed-loop steps of ``[simulation]``."""
    return cfg.run.certify_options
