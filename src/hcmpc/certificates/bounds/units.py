"""The global method's work as independent units with an exact merge (issue 22).

A *unit* is one group of ratios (those reading the same nodes,
:func:`~hcmpc.certificates.evidence.global_.groups`) over one *part* of ``X1``: the
parts are ``X1`` cut by ``split`` hyperplanes through the origin (:func:`cut_normals`:
``x_i = 0``, then ``x_i = +-x_j``; ``split = 0``: ``X1`` itself, one unit per group). A unit covers
its part with cells (:func:`~hcmpc.certificates.bounds.partition.explore`) and bounds
every ratio of its group over them (:mod:`~hcmpc.certificates.bounds.bernstein`).

The parts cover ``X1``, so the extreme of a ratio over ``X1`` is the max (sup)
or min (inf) of its extremes over the parts: :func:`merge_sides` takes the
units' proven bounds and their best witness, in unit order, so the result does
not depend on where or in which order the units ran. A unit is a pure function
of its :class:`UnitContext` (the problem data, the ratio names, the budget) and
its index; its :class:`UnitResult` is plain data (JSON for the checkpoint).
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hcmpc.certificates.bounds.bernstein import SideBound, bound_inf, bound_sup
from hcmpc.certificates.bounds.geometry import chebyshev
from hcmpc.certificates.bounds.partition import (
    BudgetExhausted,
    CellEvaluation,
    Partition,
    PartitionError,
    QPData,
    explore,
)
from hcmpc.certificates.formulas.ratios import Ratio, nodes, ratio_set, sides
from hcmpc.exceptions import one_line
from hcmpc.problem import HCMPCProblem

#: unit outcomes: bounds computed, the partition failed (an assumption or degeneracy), or the
#: budget ran out before the unit finished (it is run again on resume)
DONE, FAILED, NOT_RUN = "done", "failed", "not run"


#: unit kinds: a part explored and bounded in one unit (``unit_cells = 0``), or the two
#: phases of :mod:`~hcmpc.certificates.bounds.balance`
WHOLE, EXPLORE, BOUND = "whole", "explore", "bound"


@dataclass(frozen=True)
class Unit:
    """Group ``group`` of ratios over part ``part`` of ``X1``; ``key`` names it.

    A :data:`WHOLE` unit explores and bounds the part; an :data:`EXPLORE` unit
    covers ``pieces`` of it (none: the whole part) with at most ``unit_cells``
    new cells (``leaves``: regions its lineage found), a :data:`BOUND` unit bounds the
    ratios over ``leaves``
    (:mod:`~hcmpc.certificates.bounds.balance`).
    """

    key: str
    group: int
    part: int
    kind: str = WHOLE
    pieces: tuple = field(default=(), compare=False, repr=False)
    leaves: tuple = field(default=(), compare=False, repr=False)
    seeds: dict = field(default_factory=dict, compare=False, repr=False)
    budget: int = 0
    #: a second pass: the sides to prove again with their budgets, the others as they were
    only: dict = field(default_factory=dict, compare=False, repr=False)
    prior: dict = field(default_factory=dict, compare=False, repr=False)


@dataclass(frozen=True, eq=False)
class UnitContext:
    """Everything a unit needs, picklable (ratios are rebuilt by name in a worker).

    Attributes
    ----------
    key : str
        Fingerprint of the data (one per certification; workers cache by it).
    problem : HCMPCProblem
    groups : tuple of (nodes, ratio names)
    parts : tuple of (H, h)
        The parts of ``X1`` (``H x <= h``), in order.
    tolerance, max_pieces, max_simplices : budget of each unit
    deadline : float
        ``time.time()`` after which no unit starts and running partitions stop.
    unit_cells : int
        ``0``: one :data:`WHOLE` unit per group and part; else the balanced units
        of :mod:`~hcmpc.certificates.bounds.balance` with at most that many cells each.
    """

    key: str
    problem: HCMPCProblem
    groups: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    tolerance: float
    max_pieces: int
    max_simplices: int
    deadline: float
    unit_cells: int = 0

    def units(self) -> list[Unit]:
        """The first units, group-major (the merge order): the balanced ones grow from them."""
        if self.unit_cells:
            return [Unit(f"g{g}p{p}e0", g, p, EXPLORE) for g in range(len(self.groups))
                    for p in range(len(self.parts))]
        return [Unit(f"g{g}p{p}", g, p) for g in range(len(self.groups))
                for p in range(len(self.parts))]

    def unit_of(self, key: Any) -> Unit | None:
        """The unit a checkpoint record's ``key`` names, if it is one this context stores.

        Stored are the :data:`WHOLE` units, or (balanced) the :data:`BOUND` units
        (``g0p0e0.3b1``: bound unit 1 of the cells of exploration unit ``e0.3``).
        """
        match = _KEY.fullmatch(key) if isinstance(key, str) else None
        if match is None or bool(match["bound"]) != bool(self.unit_cells):
            return None
        g, p = int(match["g"]), int(match["p"])
        if g >= len(self.groups) or p >= len(self.parts):
            return None
        return Unit(key, g, p, BOUND if self.unit_cells else WHOLE)


_KEY = re.compile(r"g(?P<g>0|[1-9]\d{0,5})p(?P<p>0|[1-9]\d{0,5})"
                  r"(?P<bound>e0(?:\.(?:0|[1-9]\d{0,5})){0,64}b(?:0|[1-9]\d{0,5})(?:r[0-3]){0,4})?")


@dataclass(frozen=True)
class UnitResult:
    """What one unit established: per ratio and side a :class:`SideBound`, or why not.

    ``status`` is :data:`DONE`, :data:`FAILED` (``reason``, ``state``: where the
    partition failed) or :data:`NOT_RUN` (the budget ran out).
    """

    key: str
    status: str
    sides: dict[str, dict[str, SideBound]] = field(default_factory=dict)
    cells: int = 0
    pieces: int = 0
    slivers: int = 0
    simplices: int = 0
    elapsed: float = 0.0
    reason: str = ""
    state: tuple[float, ...] | None = None
    cpu: float = 0.0
    #: an exploration unit's cells, the pieces it left and the ratios' extremes at its
    #: cells' vertices (data for the next units; not stored)
    leaves: tuple = field(default=(), compare=False, repr=False)
    rest: tuple = field(default=(), compare=False, repr=False)
    extremes: dict = field(default_factory=dict, compare=False, repr=False)

    def to_json(self) -> dict[str, Any]:
        def side(b: SideBound) -> list[Any]:
            w = None if b.witness_state is None else np.asarray(b.witness_state, float).tolist()
            return [_number(b.value), _number(b.witness_value), w, bool(b.proven),
                    int(b.simplices)]

        return {"key": self.key, "status": self.status, "cells": self.cells,
                "pieces": self.pieces, "slivers": self.slivers, "simplices": self.simplices,
                "elapsed": self.elapsed, "cpu": self.cpu, "reason": self.reason,
                "state": None if self.state is None else list(self.state),
                "sides": {n: {d: side(b) for d, b in by.items()} for n, by in self.sides.items()}}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> UnitResult:
        def side(v: list[Any]) -> SideBound:
            w = None if v[2] is None else np.asarray(v[2], dtype=float)
            return SideBound(float(v[0]), float(v[1]), w, bool(v[3]), int(v[4]))

        sides_ = {n: {d: side(v) for d, v in by.items()} for n, by in data["sides"].items()}
        state = None if data.get("state") is None else tuple(float(x) for x in data["state"])
        return cls(str(data["key"]), str(data["status"]), sides_, int(data["cells"]),
                   int(data["pieces"]), int(data["slivers"]), int(data["simplices"]),
                   float(data["elapsed"]), str(data["reason"]), state,
                   float(data.get("cpu", data["elapsed"])))


def _number(x: float) -> float | str:
    """A float for JSON: an unbounded side (``inf``) as the string ``float()`` reads back."""
    x = float(x)
    return x if np.isfinite(x) else repr(x)


def cut_normals(nx: int) -> np.ndarray:
    """Normals of the hyperplanes through the origin that ``split`` cuts ``X1`` by, in order.

    The coordinate hyperplanes ``x_i = 0`` first, then ``x_i = x_j`` and ``x_i = -x_j``
    (``i < j``): up to ``nx**2`` cuts, all through the origin.
    """
    eye = np.eye(nx)
    rows = [eye[i] for i in range(nx)]
    for i in range(nx):
        for j in range(i + 1, nx):
            rows += [(eye[i] - eye[j]) / np.sqrt(2.0), (eye[i] + eye[j]) / np.sqrt(2.0)]
    return np.array(rows).reshape(-1, nx)


def parts_of(H0: np.ndarray, h0: np.ndarray, split: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """``X1 = {H0 x <= h0}`` cut by the first ``split`` hyperplanes of :func:`cut_normals`.

    Every full-dimensional piece is a part, in the order of its sign pattern (the first
    cut's side varies fastest). Every cut passes through the origin, so a cell around it
    stays a cell containing the origin (its ratios are constant along rays,
    :class:`~.partition.Leaf`). Pieces are cut one hyperplane at a time, so an empty piece
    costs one LP, not one per sign pattern below it.
    """
    nx = H0.shape[1]
    normals = cut_normals(nx)
    if split > normals.shape[0]:
        raise ValueError(f"at most {normals.shape[0]} cuts in {nx} dimensions, got {split}")
    threshold = 1e-9 * (1.0 + float(np.max(np.abs(h0))))
    pieces: list[tuple[int, np.ndarray, np.ndarray]] = [(0, H0, h0)]
    for i in range(split):
        nxt = []
        for mask, H, h in pieces:
            for bit, sign in ((0, -1.0), (1, 1.0)):  # x.n >= 0, then x.n <= 0
                Hc = np.vstack([H, sign * normals[i:i + 1]])
                hc = np.append(h, 0.0)
                norms = np.linalg.norm(Hc, axis=1)
                _, radius = chebyshev(Hc / norms[:, None], hc / norms)
                if radius > threshold:
                    nxt.append((mask | (bit << i), Hc, hc))
        pieces = nxt
    return tuple((H, h) for _, H, h in sorted(pieces, key=lambda p: p[0]))


#: per process: the ratios and QP data of the contexts seen (a Dask worker keeps a few)
_BUILT: dict[str, tuple[dict[str, Ratio], dict[tuple, QPData]]] = {}
_LOCK = threading.Lock()


def prepare(ctx: UnitContext) -> None:
    """Build (once per process) what ``ctx``'s units read: the ratios, by name, and the QPs."""
    with _LOCK:
        if ctx.key not in _BUILT:
            p = ctx.problem
            seed_cache(ctx, ratio_set(p.N, p.Ntilde, baseline=True), {})


def seed_cache(ctx: UnitContext, ratios: dict[str, Ratio], data: dict[tuple, QPData]) -> None:
    """This process's cache of ``ctx`` from what the caller built (the ratios need no pickling)."""
    while len(_BUILT) >= 4:
        _BUILT.pop(next(iter(_BUILT)))
    _BUILT[ctx.key] = (ratios, data)


def built_ratios(ctx: UnitContext) -> dict[str, Ratio]:
    """This process's ratios of ``ctx``, by name (built once, :func:`prepare`)."""
    prepare(ctx)
    return _BUILT[ctx.key][0]


def _chain(ctx: UnitContext, group_nodes: tuple[str, ...]) -> list:
    prepare(ctx)
    _, data = _BUILT[ctx.key]
    p = ctx.problem
    spec = nodes(p.N, p.Ntilde)
    out = []
    for name in group_nodes:
        key = spec[name][0]
        if key not in data:
            ocp = p.hc(key[1], key[2]) if key[0] == "hc" else p.uc(key[1])
            data[key] = QPData.build(ocp)
        out.append((name, data[key], spec[name][1], spec[name][2]))
    return out


def run_unit(ctx: UnitContext, unit: Unit) -> UnitResult:
    """Partition the unit's part of ``X1`` and bound its group's ratios over the cells.

    A balanced unit (:data:`EXPLORE`, :data:`BOUND`) runs
    :mod:`~hcmpc.certificates.bounds.balance`'s phase instead.
    """
    if unit.kind != WHOLE:
        from hcmpc.certificates.bounds import balance

        return attempt(ctx, unit, balance.explore_unit if unit.kind == EXPLORE
                       else balance.bound_unit)
    return attempt(ctx, unit, _whole)


def attempt(ctx: UnitContext, unit: Unit, work: Any) -> UnitResult:
    """``work(ctx, unit, remaining)``'s result, timed; an error or budget as the unit's status."""
    start, cpu = time.perf_counter(), time.process_time()
    remaining = ctx.deadline - time.time()
    if remaining <= 0.0:
        return UnitResult(unit.key, NOT_RUN, reason="the time limit was reached before it started")
    try:
        result = work(ctx, unit, remaining)
    except BudgetExhausted as err:
        result = UnitResult(unit.key, NOT_RUN, reason=str(err))
    except PartitionError as err:
        state = None if err.state is None else tuple(float(x) for x in err.state)
        result = UnitResult(unit.key, FAILED, reason=str(err), state=state)
    except Exception as err:  # noqa: BLE001 - as a pool or Dask worker reports it (unit_error)
        result = UnitResult(unit.key, FAILED, reason=f"{type(err).__name__}: {one_line(err)}")
    return replace(result, elapsed=time.perf_counter() - start,
                   cpu=time.process_time() - cpu)


def _whole(ctx: UnitContext, unit: Unit, remaining: float) -> UnitResult:
    group_nodes, names = ctx.groups[unit.group]
    chain = _chain(ctx, group_nodes)
    H, h = ctx.parts[unit.part]
    part = explore(H, h, chain, max_pieces=ctx.max_pieces, time_limit=max(remaining, 1.0))
    ratios = built_ratios(ctx)
    p = ctx.problem
    bounds = bound_leaves(part, {n: ratios[n] for n in names}, p.N, p.Ntilde, ctx.tolerance,
                          ctx.max_simplices)
    return UnitResult(unit.key, DONE, bounds, len(part.leaves), part.pieces, part.slivers,
                      sum(b.simplices for by in bounds.values() for b in by.values()))


def unit_error(ctx: UnitContext, unit: Unit, message: str) -> UnitResult:
    """The result of a unit whose worker raised or died (the executors' error row)."""
    return UnitResult(unit.key, FAILED, reason=message)


def bound_leaves(part: Partition, ratios: dict[str, Ratio], N: int, Nt: int, tol: float,
                 max_simplices: int, seeds: dict[str, dict[str, tuple]] | None = None,
                 only: dict[tuple[str, str], int] | None = None
                 ) -> dict[str, dict[str, SideBound]]:
    """Bernstein bounds of every ratio over the leaves of one partition, per side.

    ``seeds[name][side]``: a ratio ``(value, state)`` attained elsewhere in ``X1``
    (:func:`~.bernstein.bound_sup`'s ``seed``); ``only``: just these sides, each with
    its own budget.
    """
    by_size: dict[int, list[tuple[np.ndarray, int]]] = {}
    evals = []
    for i, leaf in enumerate(part.leaves):
        evals.append(CellEvaluation(N, Nt, leaf.laws))
        for simplex in leaf.simplices():
            Z = np.column_stack([simplex, np.ones(simplex.shape[0])])
            by_size.setdefault(Z.shape[0], []).append((Z, i))
    out: dict[str, dict[str, SideBound]] = {}
    for name, ratio in ratios.items():
        out[name] = {}
        if only is not None and not any(k[0] == name for k in only):
            continue
        forms = [ratio(e) for e in evals]
        P1 = np.array([f[0].P for f in forms])
        P2 = np.array([f[1].P for f in forms])
        S1 = np.array([f[0].scale for f in forms])
        S2 = np.array([f[1].scale for f in forms])
        for direction in sides(name):
            if only is not None and (name, direction) not in only:
                continue
            budget = max_simplices if only is None else only[name, direction]
            fn = bound_sup if direction == "sup" else bound_inf
            seed = (seeds or {}).get(name, {}).get(direction)
            bounds = []
            for simplices in by_size.values():
                Z = np.array([s[0] for s in simplices])
                idx = np.array([s[1] for s in simplices])
                bounds.append(fn(Z, P1, P2, tol, budget, S1, S2, seed, cells=idx))
            if bounds:
                out[name][direction] = merge_sides(bounds, direction)
    return out


def merge_sides(bounds: list[SideBound], direction: str) -> SideBound:
    """The bound over a union: the extreme proven bound and the extreme witness (first on ties)."""
    pick = max if direction == "sup" else min
    best = pick(bounds, key=lambda b: b.value)
    witness = pick(bounds, key=lambda b: b.witness_value)
    return SideBound(best.value, witness.witness_value, witness.witness_state,
                     all(b.proven for b in bounds), sum(b.simplices for b in bounds))
