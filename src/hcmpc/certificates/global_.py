"""Global a priori evidence for linear-quadratic problems in any dimension (``method="global"``).

For each group of ratios that read the same nodes, :func:`~hcmpc.certificates.partition.explore`
covers ``X1`` with cells on which every node's optimiser is affine, so every
ratio is one quadratic form over another on each cell. Cells are split into
simplices (a cell containing the origin by its facets away from the origin:
its laws are homogeneous, so its ratios are constant along rays) and
:mod:`~hcmpc.certificates.bernstein` proves each side within the tolerance.

The result is proven up to floating-point round-off: active sets are
identified numerically, but the laws come from exact KKT solves, are checked
at every cell vertex, and the cells cover ``X1`` by construction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.bernstein import SideBound, bound_inf, bound_sup
from hcmpc.certificates.evidence import Evidence, Progress, Side
from hcmpc.certificates.partition import CellEvaluation, Partition, PartitionError, QPData, explore
from hcmpc.certificates.ratios import Ratio, closure, nodes, sides
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope


@dataclass(frozen=True)
class GlobalBudget:
    """Limits of the global method; exceeding them leaves the affected ratios unproven."""

    tolerance: float = 1e-6
    max_pieces: int = 20000
    max_simplices: int = 200_000
    time_limit: float = 600.0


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


def _groups(ratios: dict[str, Ratio], N: int, Nt: int) -> list[tuple[tuple[str, ...], list[str]]]:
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


def global_extremes(problem: HCMPCProblem, ratios: dict[str, Ratio],
                    budget: GlobalBudget | None = None,
                    progress: Progress | None = None) -> Evidence:
    """Proven extremes over ``X1`` of every ratio of an LQ problem with polyhedral sets."""
    budget = budget or GlobalBudget()
    start = time.perf_counter()
    H0, h0 = domain_rows(problem.X1)
    N, Nt = problem.N, problem.Ntilde
    spec = nodes(N, Nt)
    data: dict[tuple, QPData] = {}

    def qp(key: tuple) -> QPData:
        if key not in data:
            ocp = problem.hc(key[1], key[2]) if key[0] == "hc" else problem.uc(key[1])
            data[key] = QPData.build(ocp)
        return data[key]

    ev = Evidence("global", tolerance=budget.tolerance)
    cells = pieces = slivers = 0
    groups = _groups(ratios, N, Nt)
    for g, (group_nodes, names) in enumerate(groups):
        if progress is not None:
            progress(f"global: partition {g + 1} of {len(groups)} ({', '.join(group_nodes)}), "
                     f"{cells} cells so far", g / len(groups))
        chain = [(name, qp(spec[name][0]), spec[name][1], spec[name][2]) for name in group_nodes]
        remaining = budget.time_limit - (time.perf_counter() - start)
        try:
            part = explore(H0, h0, chain, max_pieces=budget.max_pieces,
                           time_limit=max(remaining, 1.0))
        except PartitionError as err:
            where = "" if err.state is None else f" (at x = {np.round(err.state, 9).tolist()})"
            ev.failures.append(f"{', '.join(group_nodes)}: {err}{where}")
            for name in names:
                for direction in sides(name):
                    side = ev[name].side(direction)
                    side.reason = f"the partition of X1 failed: {err}{where}"
                    side.witness_state = err.state
            continue
        cells += len(part.leaves)
        pieces += part.pieces
        slivers += part.slivers
        _bound_group(ev, part, {n: ratios[n] for n in names}, N, Nt, budget)
    _check_witnesses(problem, ev, ratios, budget.tolerance)
    ev.n_states = cells
    ev.details = {"cells": cells, "pieces": pieces, "slivers": slivers,
                  "tolerance": budget.tolerance,
                  "elapsed_s": time.perf_counter() - start}
    return ev


def _bound_group(ev: Evidence, part: Partition, ratios: dict[str, Ratio], N: int, Nt: int,
                 budget: GlobalBudget) -> None:
    """Bernstein bounds of every ratio of one group over the leaves of its partition."""
    groups: dict[int, list[tuple[np.ndarray, int]]] = {}
    evals = []
    for i, leaf in enumerate(part.leaves):
        evals.append(CellEvaluation(N, Nt, leaf.laws))
        for simplex in leaf.simplices():
            Z = np.column_stack([simplex, np.ones(simplex.shape[0])])
            groups.setdefault(Z.shape[0], []).append((Z, i))
    for name, ratio in ratios.items():
        forms = [ratio(e) for e in evals]
        P1 = np.array([f[0].P for f in forms])
        P2 = np.array([f[1].P for f in forms])
        S1 = np.array([f[0].scale for f in forms])
        S2 = np.array([f[1].scale for f in forms])
        entry = ev[name]
        entry.n_states = len(part.leaves)
        for direction in sides(name):
            bounds = []
            for simplices in groups.values():
                Z = np.array([s[0] for s in simplices])
                idx = np.array([s[1] for s in simplices])
                fn = bound_sup if direction == "sup" else bound_inf
                bounds.append(fn(Z, P1[idx], P2[idx], budget.tolerance, budget.max_simplices,
                                 S1[idx], S2[idx]))
            if not bounds:
                continue
            if direction == "sup":
                best = max(bounds, key=lambda b: b.value)
                witness = max(bounds, key=lambda b: b.witness_value)
            else:
                best = min(bounds, key=lambda b: b.value)
                witness = min(bounds, key=lambda b: b.witness_value)
            combined = SideBound(best.value, witness.witness_value, witness.witness_state,
                                 all(b.proven for b in bounds), sum(b.simplices for b in bounds))
            side = _side(combined, direction, budget.tolerance)
            if direction == "sup":
                entry.sup = side
            else:
                entry.inf = side


def _check_witnesses(problem: HCMPCProblem, ev: Evidence, ratios: dict[str, Ratio],
                     tol: float) -> None:
    """Re-evaluate every witness with the QP solvers, independently of the partition's laws.

    The attained value becomes the ratio the solvers give at the witness state. A
    witness beyond the proven bound (an error of the laws) makes the side unproven;
    so does a gap the re-evaluated witness leaves above the tolerance.
    """
    from hcmpc.certificates.decomposition import Decomposition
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
