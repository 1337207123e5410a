"""Global a priori evidence for linear-quadratic problems in any dimension (``method="global"``).

For each group of ratios that read the same nodes,
:func:`~hcmpc.certificates.bounds.partition.explore` covers ``X1`` with cells on which
every node's optimiser is affine, so every ratio is one quadratic form over another on
each cell. Cells are split into
simplices (a cell containing the origin by its facets away from the origin:
its laws are homogeneous, so its ratios are constant along rays) and
:mod:`~hcmpc.certificates.bounds.bernstein` proves each side within the tolerance.

The result is proven up to floating-point round-off: active sets are
identified numerically, but the laws come from exact KKT solves, are checked
at every cell vertex, and the cells cover ``X1`` by construction.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.bounds import partition
from hcmpc.certificates.bounds import units as unit_jobs
from hcmpc.certificates.bounds.bernstein import SideBound
from hcmpc.certificates.bounds.partition import QPData
from hcmpc.certificates.bounds.units import (
    DONE,
    FAILED,
    Unit,
    UnitContext,
    UnitResult,
    merge_sides,
    parts_of,
    seed_cache,
)
from hcmpc.certificates.evidence.checkpoint import UnitRecordCheck
from hcmpc.certificates.evidence.evidence import Evidence, Progress, Side
from hcmpc.certificates.formulas.ratios import Ratio, closure, nodes, sides
from hcmpc.settings.certify import CertifyOptions
from hcmpc.exceptions import ConfigError
from hcmpc.execution import Job, Store, run
from hcmpc.execution.scheduler import WorkLost, kept
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.interrupts import Interrupted, clear_pending, interrupted
from hcmpc.problem import HCMPCProblem
from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope

_DEFAULTS = CertifyOptions()


@dataclass(frozen=True)
class GlobalBudget:
    """Limits of the global method; exceeding them leaves the affected ratios unproven."""

    tolerance: float = _DEFAULTS.tolerance
    max_pieces: int = 20000
    max_simplices: int = 200_000
    time_limit: float = _DEFAULTS.time_limit
    split: int = _DEFAULTS.split
    unit_cells: int = _DEFAULTS.unit_cells


def domain_rows(X1: Constraint) -> tuple[np.ndarray, np.ndarray]:
    """``(H, h)`` of the single-state polyhedral set ``X1`` (CBF rows link states: skipped).

    Raises
    ------
    ConfigError
        ``X1`` has a non-polyhedral part (use the estimate method) or is unbounded.
    """
    parts = X1.parts if isinstance(X1, Intersection) else (X1,)
    rows: list[AffineRows] = []
    for part in parts:
        if isinstance(part, (Box, Polytope)):
            rows.append(part.affine_rows())
        elif not (part.is_affine and part.links_previous):
            raise ConfigError("sets.X1", f"the global method needs a polyhedral X1; "
                              f"{type(part).__name__} is not (use method 'estimate')")
    stacked = AffineRows.stack(rows, X1.dim)
    H, h = stacked.E, stacked.e
    if H.shape[0] == 0 or not Polytope(H, h, name="sets.X1").is_bounded():
        raise ConfigError("sets.X1", "a priori certification needs a bounded X1 (it is a "
                          "statement uniform over X1); bound every state, or use "
                          "--mode a-posteriori")
    return H, h


def groups(ratios: dict[str, Ratio], N: int, Nt: int) -> list[tuple[tuple[str, ...], list[str]]]:
    """Ratios grouped by the nodes they read; a group whose nodes another group also reads joins it."""
    spec = nodes(N, Nt)
    by_nodes: dict[tuple[str, ...], list[str]] = {}
    for name, ratio in ratios.items():
        by_nodes.setdefault(closure(spec, ratio.needs), []).append(name)
    keys = sorted(by_nodes, key=len, reverse=True)
    out: list[tuple[tuple[str, ...], list[str]]] = []
    for key in keys:
        host = min((g for g in out if set(key) <= set(g[0])), key=lambda g: len(g[0]),
                   default=None)
        if host is None:
            out.append((key, list(by_nodes[key])))
        else:
            host[1].extend(by_nodes[key])
    return out


def _side(bound: SideBound, direction: str, tol: float) -> Side:
    reason = "" if bound.proven else (
        f"gap {abs(bound.value - bound.witness_value):.3g} not closed to {tol:g} within the "
        f"budget ({bound.simplices} simplices)")
    return Side(direction, bound.value, bound.witness_value, bound.witness_state,
                proven=bound.proven, reason=reason)


def _context(problem: HCMPCProblem, ratios: dict[str, Ratio], budget: GlobalBudget,
             deadline: float) -> UnitContext:
    """The units' context, its fingerprint over every QP they read, and this process's cache."""
    H0, h0 = domain_rows(problem.X1)
    N, Nt = problem.N, problem.Ntilde
    if budget.split > problem.nx ** 2:
        raise ConfigError("split", f"X1 can be cut by at most nx**2 = {problem.nx ** 2} "
                                   f"hyperplanes through the origin, got split = {budget.split}")
    spec = nodes(N, Nt)
    grouped = tuple((g, tuple(names)) for g, names in groups(ratios, N, Nt))
    data = {}
    for group_nodes, _ in grouped:
        for name in group_nodes:
            key = spec[name][0]
            if key not in data:
                ocp = problem.hc(key[1], key[2]) if key[0] == "hc" else problem.uc(key[1])
                data[key] = QPData.build(ocp)
    parts = parts_of(H0, h0, budget.split)
    digest = hashlib.sha256(repr((N, Nt, grouped, budget.tolerance, budget.max_pieces,
                                  budget.max_simplices, budget.split)
                          + ((budget.unit_cells,) if budget.unit_cells else ())
                          + (partition.algorithm(),)).encode())
    for key in sorted(data, key=repr):
        qp = data[key]
        for arr in (qp.H, qp.F, qp.Y, qp.A, qp.b, qp.s, qp.Phi, qp.Gamma, qp.Q, qp.R):
            digest.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    for H, h in parts:
        digest.update(np.ascontiguousarray(np.column_stack([H, h]), dtype=float).tobytes())
    ctx = UnitContext(digest.hexdigest()[:32], problem, grouped, parts, budget.tolerance,
                      budget.max_pieces, budget.max_simplices, deadline, budget.unit_cells)
    seed_cache(ctx, ratios, data)
    return ctx


def global_extremes(problem: HCMPCProblem, ratios: dict[str, Ratio],
                    budget: GlobalBudget | None = None,
                    progress: Progress | None = None,
                    execution: ExecutionOptions | None = None) -> Evidence:
    """Proven extremes over ``X1`` of every ratio of an LQ problem with polyhedral sets.

    The work runs as units (:mod:`~hcmpc.certificates.bounds.units`) where ``execution``
    says (default: in this process). A SIGINT/SIGTERM raises
    :class:`~hcmpc.interrupts.Interrupted` whose ``partial`` is the evidence of
    the units finished (its sides not proven), like a run out of time.
    """
    budget = budget or GlobalBudget()
    execution = execution or ExecutionOptions()
    start = time.perf_counter()
    ctx = _context(problem, ratios, budget, time.time() + budget.time_limit)
    units = ctx.units()
    setup_s = time.perf_counter() - start

    def on_result(result: UnitResult, results: dict[str, UnitResult]) -> None:
        if progress is not None:
            done = [r for r in results.values() if r.status == DONE]
            progress(f"global: {len(results)} of {len(units)} work units, "
                     f"{sum(r.cells for r in done)} cells; {_best(done)}",
                     len(results) / max(1, len(units)))

    results, stop = execute(ctx, units, execution, on_result, ratios=ratios)
    unit_cpu = {u.key: results[u.key].cpu for u in units if u.key in results}
    merge_start = time.perf_counter()
    ev = Evidence("global", tolerance=budget.tolerance)
    _merge(ev, ctx, _current(ctx, units), results, stop)
    _check_witnesses(problem, ev, ratios, budget.tolerance)
    done = [results[u.key] for u in units if u.key in results]
    unit_s = [r.elapsed for r in done]
    ev.n_states = sum(r.cells for r in done)
    ev.details = {"cells": ev.n_states, "pieces": sum(r.pieces for r in done),
                  "slivers": sum(r.slivers for r in done), "tolerance": budget.tolerance,
                  "units": len(units), "units_done": sum(r.status == DONE for r in done),
                  "split": budget.split, "executor": execution.kind,
                  "workers": execution.workers if execution.kind == "process" else 1,
                  "setup_s": setup_s, "merge_s": time.perf_counter() - merge_start,
                  "unit_s_total": float(sum(unit_s)), "unit_s_max": max(unit_s, default=0.0),
                  "elapsed_s": time.perf_counter() - start}
    if budget.unit_cells:  # the balanced units' CPU seconds, for a projection over their DAG
        ev.details.update(unit_cells=budget.unit_cells, unit_cpu_s=unit_cpu)
    if stop is not None:
        ev.details["interrupted_by"] = stop.signal_name
        raise interrupted(stop, ev)
    return ev


def execute(ctx: UnitContext, units: list[Unit], execution: ExecutionOptions,
            on_result: Callable[[UnitResult, dict[str, UnitResult]], None] | None = None,
            ratios: dict[str, Ratio] | None = None
            ) -> tuple[dict[str, UnitResult], Interrupted | None]:
    """Run the units not yet in the checkpoint; every result by key, and the interrupt, if any.

    The checkpoint (``execution.checkpoint``) is the resumable store of
    :mod:`hcmpc.execution.store`: this certification's units are appended
    under a header naming its key (the problem data and options), the units
    of other certifications in the file are kept, and with ``resume`` (the
    default) the finished units of this one are reused, those only whose keyed
    digest verifies and that :class:`~.checkpoint.UnitRecordCheck` accepts
    (schema, and every proven bound checked at its witness with ``ratios``);
    the others are computed again.

    Balanced units (``ctx.unit_cells``) run in rounds on the same workers (the
    runner's ``more``): the units a finished round leads to
    (:func:`~hcmpc.certificates.bounds.balance.grow`) are appended to ``units`` and run
    in the next round; only the bounding units
    are stored (an exploration unit's cells are computed again on resume, its
    bounding units reused).
    """
    store = None
    results: dict[str, UnitResult] = {}
    if execution.checkpoint is not None:
        store = Store(execution.checkpoint, "checkpoint", run=ctx.key,
                      header={"units": len(units)}, what="certification work units")
        if execution.resume:
            check = UnitRecordCheck(ctx, ratios)
            for record in store.load(run=ctx.key, check=check).values():
                result = UnitResult.from_json(record)
                results[result.key] = result
    todo = [u for u in units if u.key not in results]

    def on_row(result: UnitResult) -> None:
        results[result.key] = result
        if store is not None and result.status == DONE and ctx.unit_of(result.key):
            store.append(result.to_json())
        if on_result is not None:
            on_result(result, results)

    job = Job(unit_jobs.run_unit, unit_jobs.prepare, unit_jobs.unit_error, "hcmpc-certify")
    ran = list(todo)

    def more() -> list[Unit]:  # the next round (balanced units), on the same workers
        ran[:] = _grow(ctx, ran, units, results)
        return list(ran)

    try:
        run(job, ctx, todo, on_row, execution, more if ctx.unit_cells else None)
    except KeyboardInterrupt as err:
        clear_pending()  # handled here: the solves of the report must not raise it again
        return results, interrupted(err)
    except WorkLost as err:  # no certificate from lost units: the finished ones are kept
        done = sum(r.status == DONE for r in results.values())
        raise WorkLost(f"{err}; {kept(store, done, len(units))}") from None
    finally:
        if store is not None:
            store.close()
    return results, None


def _grow(ctx: UnitContext, ran: list[Unit], units: list[Unit],
          results: dict[str, UnitResult]) -> list[Unit]:
    """The next round of balanced units (:func:`~.balance.grow`); none for whole units."""
    if not ctx.unit_cells:
        return []
    from hcmpc.certificates.bounds.balance import grow

    return grow(ctx, ran, units, results)


def _current(ctx: UnitContext, units: list[Unit]) -> list[Unit]:
    """The units the merge reads (:func:`~.balance.current`): all, for whole units."""
    if not ctx.unit_cells:
        return units
    from hcmpc.certificates.bounds.balance import current

    return current(units)


def _best(done: list[UnitResult]) -> str:
    """The progress line's bound on ``alpha_implicit`` (Lemma 3, opt_alpha) over the units done.

    The certificate is ``alpha_implicit = 1 - sup`` of the ``implicit_alpha`` ratio
    ``num/den``: the ratio's proven sup over the cells done bounds ``alpha_implicit``
    from below there, and the largest ratio attained bounds it from above for good
    (more cells can only raise the sup). The line names the certificate and shows
    its value, never the ratio's under the certificate's name.
    """
    bounds = [r.sides["implicit_alpha"]["sup"] for r in done if "implicit_alpha" in r.sides]
    if not bounds:
        return "no bound yet"
    b = merge_sides(bounds, "sup")
    return (f"alpha_implicit >= {1.0 - b.value:.6g} over the cells done, <= "
            f"{1.0 - b.witness_value:.6g} (attained; gap {abs(b.value - b.witness_value):.2g})")


def _merge(ev: Evidence, ctx: UnitContext, units: list[Unit], results: dict[str, UnitResult],
           stop: Interrupted | None) -> None:
    """Every side over ``X1`` from the units' sides (:func:`~.units.merge_sides`), in unit order."""
    tol = ctx.tolerance
    for g, (group_nodes, names) in enumerate(ctx.groups):
        mine = [results.get(u.key) for u in units if u.group == g]
        failed = [r for r in mine if r is not None and r.status == FAILED]
        done = [r for r in mine if r is not None and r.status == DONE]
        if failed:
            err = failed[0]
            where = "" if err.state is None else f" (at x = {np.round(err.state, 9).tolist()})"
            ev.failures.append(f"{', '.join(group_nodes)}: {err.reason}{where}")
        for name in names:
            ev[name].n_states = sum(r.cells for r in done)
            for direction in sides(name):
                side = ev[name].side(direction)
                if failed:
                    side.reason = f"the partition of X1 failed: {failed[0].reason}{where}"
                    side.witness_state = (None if failed[0].state is None
                                          else np.asarray(failed[0].state, dtype=float))
                    continue
                bounds = [r.sides[name][direction] for r in done
                          if direction in r.sides.get(name, {})]
                if bounds:
                    side = _side(merge_sides(bounds, direction), direction, tol)
                    setattr(ev[name], direction, side)
                if len(done) < len(mine):
                    side.proven = False
                    side.reason = _unfinished(side, len(done), len(mine), stop)


def _unfinished(side: Side, done: int, total: int, stop: Interrupted | None) -> str:
    why = "interrupted by " + stop.signal_name if stop is not None else "time or piece budget"
    text = (f"not proven within the budget ({why}): {done} of {total} work units of its group "
            "done, the rest of X1 not examined")
    if side.available:
        text += (f"; over the units done the bound is {side.value:.9g}, best witness "
                 f"{side.witness_value:.9g}, gap {side.gap:.3g}")
    return text


def _check_witnesses(problem: HCMPCProblem, ev: Evidence, ratios: dict[str, Ratio],
                     tol: float) -> None:
    """Re-evaluate every witness with the QP solvers, independently of the partition's laws.

    The attained value becomes the ratio the solvers give at the witness state. A
    witness beyond the proven bound (an error of the laws) makes the side unproven;
    so does a gap the re-evaluated witness leaves above the tolerance.
    """
    from hcmpc.certificates.evidence.decomposition import Decomposition
    from hcmpc.controller import HCMPC

    mpc = HCMPC(problem)
    for name, ratio in ratios.items():
        for direction in sides(name):
            side = ev[name].side(direction)
            if not (side.proven and side.witness_state is not None):
                continue
            pair = Decomposition(mpc, side.witness_state).ratio(ratio)
            if pair is None or not pair[1] > 0.0:
                continue  # the origin (a homogeneous limit) or an unsolvable point
            seen = pair[0] / pair[1]
            worse = seen - side.value if direction == "sup" else side.value - seen
            scale = 1e-9 * (1.0 + abs(side.value))
            side.witness_value = seen
            if worse > scale:
                side.proven = False
                side.reason = (f"the ratio at the witness state, {seen:.12g}, lies beyond the "
                               f"proven bound {side.value:.12g} (a numerical error of the "
                               "partition's laws)")
            elif -worse > tol + scale:
                side.proven = False
                side.reason = (f"the ratio at the witness state is {seen:.12g}, {-worse:.3g} from "
                               f"the proven bound (tolerance {tol:g})")
