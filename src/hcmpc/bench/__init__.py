"""Closed-loop benchmarks: hcmpc's backends side by side with plain CasADi + IPOPT and do-mpc.

:func:`run` builds every method for a benchmark problem, then runs the
closed loops **in one process, interleaved**: for each repeat, every method
runs its closed loop once, in an order rotated from repeat to repeat, so a
slow phase of the machine hits all methods alike. Each closed loop starts
from the example's ``x0``, applies the first input to the model for
``steps`` steps and warm-starts each solve from the previous solution
shifted by one stage.

Timing is the wall time of one controller step as a user's loop sees it:
the warm-start shift plus the solve plus building the result, measured with
``time.perf_counter`` around the call, with the garbage collector paused
during a closed loop. Step 0 (a cold start; for ``rti`` a converged IPOPT
solve) is reported separately as ``step0_ms`` and left out of
``median_ms``/``mean_ms``/``max_ms``, which pool all repeats.

Rows: ``hcmpc-<backend>`` for each hcmpc backend that supports the problem
(``hcmpc-rti`` is the real-time iteration: one QP per step, not a converged
optimum), ``casadi-ipopt`` (``casadi.Opti`` + IPOPT defaults) and ``do-mpc``.
A method that cannot be built or fails in a closed loop keeps its row with
an ``error`` string; the benchmark continues.
"""

from __future__ import annotations

import gc
import logging
import os
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

import numpy as np

from hcmpc._json import json_ready
from hcmpc.bench._cases import BENCHMARKS, PAPER_TABLE1, Case, Variant, make_case
from hcmpc.bench._controllers import (
    CasadiIpoptController,
    ControllerFailure,
    DoMPCController,
    HcmpcController,
)
from hcmpc.bench._machine import _peak_rss_mb, _rss_mb, machine_info
from hcmpc.bench._report import absent_peers, format_table, peer_hint
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted, interrupted
from hcmpc.bench.options import BenchOptions
from hcmpc.limits import check_steps

__all__ = ["BENCHMARKS", "PAPER_TABLE1", "format_table", "run"]

log = logging.getLogger(__name__)

PEERS = ("casadi-ipopt", "do-mpc")


def hcmpc_backends() -> list[str]:
    """hcmpc backends tried, in row order: every registered one, as declared (those that do not
    support a problem are skipped)."""
    from hcmpc.solvers import backends_with

    return backends_with()


class _quiet_warnings:
    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore")

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


# ----------------------------------------------------------------------------- methods
def _methods(case: Case, variant: Variant,
             selected: list[str] | None) -> list[tuple[str, Callable[[], Any]]]:
    from hcmpc.solvers import get_backend

    rows: list[tuple[str, Callable[[], Any]]] = []
    for backend in hcmpc_backends():
        if selected is not None and backend not in selected and f"hcmpc-{backend}" not in selected:
            continue
        try:
            reason = get_backend(backend).supports(variant.ocp)
        except Exception as err:  # noqa: BLE001 - unavailable backend: keep it as an error row
            rows.append((f"hcmpc-{backend}", _raiser(f"unavailable: {err}")))
            continue
        if reason:
            continue
        rows.append((f"hcmpc-{backend}", _hcmpc_maker(variant, backend)))
    if selected is None or "casadi-ipopt" in selected:
        rows.append(("casadi-ipopt", lambda: CasadiIpoptController(variant.ocp)))
    if selected is None or "do-mpc" in selected:
        model_dt = getattr(variant.family.dynamics, "dt", None)  # None: a model without one
        dt = 1.0 if model_dt is None else float(model_dt)
        rows.append(("do-mpc", lambda: DoMPCController(variant.ocp, dt=dt)))
    return rows


def _check_rows(selected: list[str] | None) -> None:
    """Every name in ``--backends`` must name a row (an empty table is no benchmark)."""
    if selected is None:
        return
    known = hcmpc_backends()
    valid = {*known, *(f"hcmpc-{b}" for b in known), *PEERS}
    unknown = [b for b in selected if b not in valid]
    if unknown or not selected:
        what = f"unknown row names {unknown}" if unknown else "no row names given"
        raise ConfigError("bench.backends", f"{what}; choose from {', '.join([*known, *PEERS])} "
                                            "(an hcmpc backend may also be written hcmpc-NAME)")


def _hcmpc_maker(variant: Variant, backend: str) -> Callable[[], Any]:
    return lambda: HcmpcController(variant.ocp, backend)


def _raiser(message: str) -> Callable[[], Any]:
    def build() -> Any:
        raise RuntimeError(message)

    return build


# ----------------------------------------------------------------------------- one closed loop
def _closed_loop(ctrl: Any, variant: Variant, steps: int) -> dict[str, Any]:
    ocp = variant.ocp
    plant = ocp.dynamics.step
    cost = ocp.cost
    X1 = variant.family.X1
    lower = getattr(ocp.inputs, "lower", None)
    upper = getattr(ocp.inputs, "upper", None)
    x = np.asarray(variant.x0, dtype=float).copy()
    times, iters = [], []
    J, viol = 0.0, 0.0
    error = None
    ctrl.reset()
    gc.collect()
    gc.disable()
    try:
        for k in range(steps):
            start = time.perf_counter()
            try:
                u, it = ctrl.step(x)
            except ControllerFailure as err:
                error = f"step {k}: {err}"
                break
            times.append(time.perf_counter() - start)
            iters.append(it)
            u = np.asarray(u, dtype=float).reshape(-1)
            J += float(cost(x, u))
            x_next = np.asarray(plant(x, u), dtype=float).reshape(-1)
            viol = max(viol, float(X1.violation(x_next, x)))
            if lower is not None:
                viol = max(viol, float(np.max(lower - u)), float(np.max(u - upper)))
            x = x_next
    finally:
        gc.enable()
    return {"times": times, "iterations": iters, "J": J, "violation": viol, "error": error,
            "final_state_norm": float(np.linalg.norm(x)),
            "fallbacks": getattr(ctrl, "fallbacks", None)}


def _summary(runs: list[dict[str, Any]], steps: int) -> dict[str, Any]:
    later = np.array([t for r in runs for t in r["times"][1:]]) * 1e3
    first = np.array([r["times"][0] for r in runs if r["times"]]) * 1e3
    last = runs[-1]
    errors = [r["error"] for r in runs if r["error"]]
    out: dict[str, Any] = {
        "median_ms": float(np.median(later)) if later.size else None,
        "mean_ms": float(np.mean(later)) if later.size else None,
        "max_ms": float(np.max(later)) if later.size else None,
        "p95_ms": float(np.percentile(later, 95)) if later.size else None,
        "step0_ms": float(np.median(first)) if first.size else None,
        "closed_loop_cost": last["J"] if not last["error"] else None,
        "max_violation": last["violation"] if not last["error"] else None,
        "mean_iterations": float(np.mean([i for r in runs for i in r["iterations"][1:]]))
        if later.size else None,
        "steps": steps,
        "repeats": len(runs),
        "final_state_norm": last["final_state_norm"],
    }
    fallbacks = [int(r["fallbacks"]) for r in runs if r.get("fallbacks") is not None]
    if fallbacks:
        out["converged_fallbacks"] = int(sum(fallbacks))
    costs = [r["J"] for r in runs if not r["error"]]
    if len(costs) > 1:
        out["cost_spread_over_repeats"] = float(max(costs) - min(costs))
    if errors:
        out["error"] = errors[0]
    return out


def _ratios(results: dict[str, dict[str, Any]]) -> None:
    """Add ``speedup_vs_<peer>`` (peer median / row median) and relative costs, in place."""
    for peer in ("do-mpc", "casadi-ipopt", "hcmpc-ipopt"):
        ref = results.get(peer, {})
        ref_med, ref_J = ref.get("median_ms"), ref.get("closed_loop_cost")
        key = peer.replace("-", "_")
        for row in results.values():
            med, J = row.get("median_ms"), row.get("closed_loop_cost")
            row[f"speedup_vs_{key}"] = ref_med / med if ref_med and med else None
            row[f"rel_cost_vs_{key}"] = (J - ref_J) / abs(ref_J) if J is not None and ref_J \
                else None


# ----------------------------------------------------------------------------- public entry
def run(name: str, steps: int | None = None, repeat: int | None = None,
        backends: list[str] | None = None,
        progress: Callable[[str, float], None] | None = None) -> dict:
    """Run the benchmark ``name`` and return a JSON-ready dict.

    Parameters
    ----------
    name : str
        A benchmark of :data:`BENCHMARKS` (quadrotor: N = 17 with N - Ntilde
        in {3, 7, 11, 15} and the fully constrained MPC, Table 1 of the paper,
        100 steps from the paper's ``x0``; double integrator N = 20, Ntilde =
        10; scalar N = 5, Ntilde = 3), or any configuration (a TOML file or a
        built-in config name): its HC-MPC problem from its ``[simulation] x0``.
    steps : int, optional
        Closed-loop steps per run (``None``: the :class:`~hcmpc.bench.options.BenchOptions`
        default).
    repeat : int, optional
        Closed loops per method (interleaved round-robin, see the module docstring).
    backends : list of str, optional
        Restrict the rows: hcmpc backend names (``"fatrop"`` or
        ``"hcmpc-fatrop"``) and/or ``"casadi-ipopt"``, ``"do-mpc"``.
    progress : callable, optional
        ``progress(message, fraction)`` after each build and each closed loop
        (the CLI draws it).

    Returns
    -------
    dict
        ``results`` maps each row name to ``{median_ms, mean_ms, max_ms, p95_ms,
        step0_ms, closed_loop_cost, max_violation, mean_iterations, build_s,
        speedup_vs_do_mpc, speedup_vs_casadi_ipopt, rel_cost_vs_..., ...}`` for
        the primary variant (the quadrotor's fully constrained MPC) with every
        variant under ``variants``; ``machine`` describes the computer;
        ``peak_rss_mb`` is the process's peak resident memory.
    """
    given = {k: v for k, v in (("steps", steps), ("repeat", repeat)) if v is not None}
    try:
        options = BenchOptions(**given)
    except ConfigError as err:
        raise err.renamed(f"bench.{err.field}") from None
    steps, repeat = options.steps, options.repeat
    _check_rows(backends)
    started = time.perf_counter()
    case = make_case(name)
    for variant in case.variants:  # HCMPC_MAX_STEPS and the memory limit (hcmpc.limits)
        check_steps(steps, variant.ocp.nx, variant.ocp.nu, field="bench.steps")
    machine = machine_info()
    by_variant: dict[str, dict[str, dict[str, Any]]] = {}
    report = progress or (lambda message, fraction: None)
    stop: Interrupted | None = None
    absent = absent_peers(backends)  # said once in the output, not a row of every variant
    for v_index, variant in enumerate(case.variants):
        try:
            by_variant[variant.label] = _run_variant(name, case, v_index, backends, absent,
                                                     steps, repeat, report)
        except KeyboardInterrupt as err:  # keep every closed loop completed so far
            stop = interrupted(err)
            if isinstance(stop.partial, dict):
                by_variant[variant.label] = stop.partial
            break
    out = _output(name, case, by_variant, steps, repeat, backends, absent, machine, started)
    if stop is not None:
        stop.note = stop.note or "partial benchmark: the closed loops completed before it"
        raise interrupted(stop, partial=out) from None
    return out


def _run_variant(name: str, case: Case, v_index: int, backends: list[str] | None,
                 absent: dict[str, str], steps: int, repeat: int,
                 report: Callable[[str, float], None]) -> dict[str, dict[str, Any]]:
    """Build every method for one variant and run its interleaved closed loops.

    Raises
    ------
    Interrupted
        With ``partial`` the results of the closed loops completed before the signal.
    """
    variant = case.variants[v_index]
    rows = [r for r in _methods(case, variant, backends) if r[0] not in absent]
    share = 1.0 / len(case.variants)
    units = max(len(rows) * (1 + repeat), 1)
    done = 0
    built: dict[str, Any] = {}
    meta: dict[str, dict[str, Any]] = {}
    runs: dict[str, list[dict[str, Any]]] = {}
    try:
        for row, make in rows:
            report(f"{variant.label}: building {row}", share * (v_index + done / units))
            done += 1
            meta[row] = _build(name, variant, row, make, built)
        runs = {row: [] for row in built}
        order = list(built)
        for r in range(repeat):
            shift_by = r % max(len(order), 1)
            for row in order[shift_by:] + order[:shift_by]:
                report(f"{variant.label}: closed loop {r + 1}/{repeat} of {row}",
                       share * (v_index + done / units))
                done += 1
                if runs[row] and runs[row][-1]["error"]:
                    continue
                runs[row].append(_one_run(built[row], variant, steps))
            log.info("%s %s: repeat %d/%d done", name, variant.label, r + 1, repeat)
    except KeyboardInterrupt as err:
        raise interrupted(err, partial=_variant_results(rows, runs, meta, steps)) from None
    finally:
        built.clear()
        gc.collect()
    return _variant_results(rows, runs, meta, steps)


def _build(name: str, variant: Variant, row: str, make: Callable[[], Any],
           built: dict[str, Any]) -> dict[str, Any]:
    """Build one method into ``built[row]``; its metadata (or the error that stopped it)."""
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    try:
        with _quiet_warnings():
            built[row] = make()
        meta = {"build_s": time.perf_counter() - t0, **built[row].info()}
    except Exception as err:  # noqa: BLE001 - a peer that cannot run keeps an error row
        built.pop(row, None)  # never time a method whose build failed
        meta = {"error": f"build failed: {type(err).__name__}: {err}{peer_hint(err)}"}
        log.warning("%s / %s: %s", name, row, meta["error"])
    meta["build_rss_mb"] = round(_rss_mb() - rss0, 1)
    log.info("%s %s: built %s in %.1f s", name, variant.label, row, time.perf_counter() - t0)
    return meta


def _one_run(ctrl: Any, variant: Variant, steps: int) -> dict[str, Any]:
    try:
        with _quiet_warnings():
            return _closed_loop(ctrl, variant, steps)
    except Exception as err:  # noqa: BLE001 - keep the row, record why it stopped
        return {"times": [], "iterations": [], "J": 0.0, "violation": 0.0,
                "error": f"{type(err).__name__}: {err}", "final_state_norm": float("nan")}


def _variant_results(rows: list[tuple[str, Any]], runs: dict[str, list[dict[str, Any]]],
                     meta: dict[str, dict[str, Any]], steps: int) -> dict[str, dict[str, Any]]:
    """Rows of one variant from the closed loops run (rows not built or run keep their meta)."""
    results: dict[str, dict[str, Any]] = {}
    for row, _ in rows:
        if row not in meta:
            continue
        results[row] = dict(_summary(runs[row], steps), **meta[row]) if runs.get(row) \
            else dict(meta[row])
    _ratios(results)
    return results


def _output(name: str, case: Case, by_variant: dict[str, dict[str, dict[str, Any]]],
            steps: int, repeat: int, backends: list[str] | None, absent: dict[str, str],
            machine: dict[str, Any], started: float) -> dict[str, Any]:
    """The JSON-ready result of :func:`run` from the variants run."""
    primary = by_variant.get(case.primary, {})
    top: dict[str, dict[str, Any]] = {}
    for row, metrics in primary.items():
        top[row] = dict(metrics)
        if len(case.variants) > 1:
            top[row]["variants"] = {lbl: res.get(row, {"error": "not run"})
                                    for lbl, res in by_variant.items()}
    out: dict[str, Any] = {
        "benchmark": name,
        "primary_variant": case.primary,
        "variants": {v.label: {"description": v.description, "N": v.ocp.N,
                               "n_constrained": v.n_constrained, "x0": v.x0.tolist()}
                     for v in case.variants},
        "settings": {"steps": steps, "repeat": repeat, "backends": backends,
                     "timing": "wall time of shift + solve per step, step 0 excluded, "
                               "repeats pooled; gc paused during closed loops"},
        "results": top,
        "absent_peers": absent,
        "machine": machine,
        "peak_rss_mb": round(_peak_rss_mb(), 1),
        "wall_s": round(time.perf_counter() - started, 1),
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    out["machine"]["load_average_end"] = [round(v, 2) for v in os.getloadavg()] \
        if hasattr(os, "getloadavg") else None
    if name == "quadrotor":
        out["paper_table1"] = PAPER_TABLE1
    return json_ready(out)


