"""Exact extremes over ``X1`` for one-dimensional linear-quadratic problems (``method="exact"``).

Every problem a ratio reads has an explicit piecewise-affine solution in its
scalar initial state (:mod:`hcmpc.certificates.bounds.mpqp`). Composing the region
laws along the nodes gives a partition of ``X1 = [lo, hi]`` into cells on which
every ratio is one quadratic over another; its extrema lie at the cell ends
or at the real roots of ``P'Q - PQ'``, which are found exactly. A grid would
miss kinks (for (5,3) the worst alpha sits on a region boundary). At the
origin (``0/0``) the limit of the homogeneous quadratics is used.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable

import numpy as np

from hcmpc.certificates.bounds.mpqp import ExplicitSolver, feasible_interval
from hcmpc.certificates.bounds.partition import PartitionError
from hcmpc.certificates.evidence.decomposition import Decomposition
from hcmpc.certificates.evidence.evidence import Evidence, Extreme, Progress, failed_evidence
from hcmpc.certificates.formulas.ratios import Ratio
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.sets.polyhedral import Box
from hcmpc.solution import Solution
from hcmpc.solvers.base import BuiltSolver, build_solver

RatioPair = tuple[float, float]


def interval_of(problem: HCMPCProblem) -> tuple[float, float]:
    """``X1 = [lo, hi]`` of a one-dimensional problem with a bounded box ``X1``."""
    X1 = problem.X1
    if not (isinstance(X1, Box) and problem.nx == 1 and X1.is_bounded):
        raise ConfigError("certify.method", "the exact method needs a one-dimensional state and a "
                                            "bounded box X1")
    return float(X1.lower[0]), float(X1.upper[0])


class ExplicitSolvers:
    """Explicit (region-law) solvers of every problem the certificates read, built once.

    Has the solver-provider interface the decomposition reads (``N``,
    ``Ntilde``, ``solve``, ``hc(n, Ntilde)``, ``uc(M)``, ``tail()``). Each problem
    is partitioned on the interval of initial states where it is feasible,
    intersected with the range it is evaluated on.
    """

    def __init__(self, mpc: HCMPC) -> None:
        self.problem = mpc.problem
        self.N, self.Ntilde = mpc.N, mpc.Ntilde
        self.lo, self.hi = interval_of(self.problem)
        self._qp: dict[tuple, BuiltSolver] = {}
        self._explicit: dict[tuple, ExplicitSolver] = {}

    def _qp_solver(self, key: tuple) -> BuiltSolver:
        if key not in self._qp:
            ocp = self.problem.hc(key[1], key[2]) if key[0] == "hc" else self.problem.uc(key[1])
            self._qp[key] = build_solver(ocp, "daqp")
        return self._qp[key]

    def install(self, key: tuple, a: float | None = None, b: float | None = None) -> ExplicitSolver | None:
        """The explicit solver of ``key`` on ``[a, b]`` (default ``X1``) clipped to its feasible set.

        Returns None when the problem is infeasible on all of ``[a, b]``; outside
        the feasible interval the QP fallback reports infeasibility.
        """
        a = self.lo if a is None else a
        b = self.hi if b is None else b
        current = self._explicit.get(key)
        if current is not None and current.pqp.lo <= a + 1e-12 and current.pqp.hi >= b - 1e-12:
            return current
        solver = self._qp_solver(key)
        feasible = feasible_interval(solver.qp)  # type: ignore[attr-defined]
        if feasible is None or feasible[0] > b or feasible[1] < a:
            return None
        if current is not None:
            a, b = min(a, current.pqp.lo), max(b, current.pqp.hi)
        explicit = ExplicitSolver(solver, max(a, feasible[0]), min(b, feasible[1]))
        self._explicit[key] = explicit
        return explicit

    def get(self, key: tuple) -> BuiltSolver:
        return self._explicit.get(key) or self.install(key) or self._qp_solver(key)

    # solver-provider interface
    @property
    def solver(self) -> BuiltSolver:
        return self.get(("hc", self.N, self.Ntilde))

    def solve(self, x: np.ndarray, warm_start: Solution | None = None,
              check: bool = True) -> Solution:
        return self.solver.solve(x, warm_start=warm_start, check=check)

    def hc(self, N: int, Ntilde: int) -> BuiltSolver:
        return self.get(("hc", N, Ntilde))

    def uc(self, M: int) -> BuiltSolver:
        return self.get(("uc", M))

    def tail(self) -> BuiltSolver:
        return self.hc(self.Ntilde, self.Ntilde)


def _preimage(f: Callable[[float], float], pieces: list[float], targets: Iterable[float]) -> list[
    float
]:
    """Points where the piecewise-affine ``f`` (affine between ``pieces``) hits ``targets``."""
    targets = list(targets)
    out = []
    for a, b in itertools.pairwise(pieces):
        if b - a < 1e-13:
            continue
        t1, t2 = a + 0.25 * (b - a), a + 0.75 * (b - a)
        y1, y2 = f(t1), f(t2)
        slope = (y2 - y1) / (t2 - t1)
        if abs(slope) < 1e-13:
            continue
        intercept = y1 - slope * t1
        for t in targets:
            x = (t - intercept) / slope
            if a + 1e-12 < x < b - 1e-12:
                out.append(float(x))
    return out


def merge(points: Iterable[float], tol: float = 1e-11) -> list[float]:
    """Sorted points with near-duplicates removed."""
    out: list[float] = []
    for p in sorted(points):
        if not out or p - out[-1] > tol:
            out.append(p)
    return out


def _range(f: Callable[[float], float], pieces: list[float]) -> tuple[float, float]:
    """Range of a continuous piecewise-affine ``f`` (extremes at piece ends)."""
    values = [f(p) for p in pieces]
    return min(values), max(values)


def _breaks(solver: ExplicitSolver | None) -> list[float]:
    return [] if solver is None else list(solver.breakpoints)


def cells(ex: ExplicitSolvers, ratios: dict[str, Ratio]) -> list[float]:
    """The composite partition of ``X1``: every point where a node read by ``ratios`` changes law."""
    N, Nt, lo, hi = ex.N, ex.Ntilde, ex.lo, ex.hi
    needs = {n for r in ratios.values() for n in r.needs}
    hc = ex.install(("hc", N, Nt))
    if hc is None or hc.pqp.lo > lo + 1e-9 or hc.pqp.hi < hi - 1e-9:
        feasible = None if hc is None else (hc.pqp.lo, hc.pqp.hi)
        witness = lo if feasible is None or feasible[0] > lo + 1e-9 else hi
        raise PartitionError(
            f"HC(N={N}, Ntilde={Nt}) is infeasible on part of X1 = [{lo}, {hi}] (feasible for "
            f"x0 in {feasible}); a priori certificates need X1 control invariant (Assumption 2)",
            np.array([witness]))
    tail, short, full = ex.install(("hc", Nt, Nt)), ex.install(("uc", Nt - 1)), ex.install(("uc", Nt))
    aux_breaks = [b for s in (tail, short, full) for b in _breaks(s)]

    def traj(solver: BuiltSolver, n: int) -> Callable[[float], float]:
        return lambda t: float(solver.solve(np.array([t])).states[n][0])

    B0 = merge([lo, hi] + list(hc.breakpoints))
    x_next = traj(hc, 1)
    B1 = merge(B0 + _preimage(x_next, B0, hc.breakpoints))
    x_s = traj(hc, N - Nt + 1)
    Bs = merge(B0 + _preimage(x_s, B0, aux_breaks))
    x_p = lambda t: float(hc.solve(np.array([x_next(t)])).states[N - Nt][0])
    Bp = merge(B1 + _preimage(x_p, B1, aux_breaks))
    out = Bs + Bp
    if any(n.startswith("c2[") for n in needs) and short is not None:
        for n in range(1, Nt):
            y_n = lambda t, n=n: float(short.solve(np.array([x_s(t)])).states[n][0])
            a, b = _range(y_n, Bs)
            # the feasible set of V_M is an interval containing X1 and the range of y_n
            solver = ex.install(("uc", Nt - n), min(a, lo), max(b, hi))
            out += _preimage(y_n, Bs, _breaks(solver))
    if any(n.startswith("lcss[") or n.endswith("_x") for n in needs):
        out += aux_breaks[: len(_breaks(tail)) + len(_breaks(short))]
        for n in range(Nt + 1, N + 1):
            solver = ex.install(("hc", n, Nt))
            out += _preimage(traj(hc, N - n), B0, _breaks(solver))
    return merge(c for c in out + [0.0] if lo <= c <= hi)


#: where each cell is sampled, as fractions of its width, and the inverse Vandermonde matrix
#: that turns three samples into the coefficients (a, b, c) of a s^2 + b s + c
SAMPLES = np.array([0.2, 0.5, 0.8])
_FIT = np.linalg.inv(np.vander(SAMPLES, 3))


def cell_candidates(pairs: list[RatioPair], ts: np.ndarray, a: float, b: float) -> tuple[
    list[float], np.ndarray, np.ndarray
]:
    """Candidate extremisers of ``P/Q`` on ``[a, b]`` from its three samples at :data:`SAMPLES`.

    ``P`` and ``Q`` are quadratics on the cell, interpolated in the local
    coordinate ``s = (t - a) / (b - a)`` so that narrow cells stay well
    conditioned; the candidates are the ends and the real roots in (0, 1) of

    .. math:: P'Q - PQ' = (a_1 b_2 - a_2 b_1) s^2 + 2 (a_1 c_2 - a_2 c_1) s + (b_1 c_2 - b_2 c_1).

    Returns the candidates in ``t`` and the coefficients of ``P, Q`` in ``s``.
    """
    width = b - a
    P = _FIT @ np.array([p[0] for p in pairs])
    Q = _FIT @ np.array([p[1] for p in pairs])
    (a1, b1, c1), (a2, b2, c2) = P, Q
    W = np.array([a1 * b2 - a2 * b1, 2.0 * (a1 * c2 - a2 * c1), b1 * c2 - b2 * c1])
    scale = float(np.max(np.abs(W)))
    W = np.where(np.abs(W) < 1e-12 * scale, 0.0, W)  # round-off of an identically zero term
    roots: list[float] = []
    if W[0] != 0.0:
        disc = W[1] * W[1] - 4.0 * W[0] * W[2]
        if disc >= 0.0:
            sq = np.sqrt(disc)
            roots = [(-W[1] - sq) / (2.0 * W[0]), (-W[1] + sq) / (2.0 * W[0])]
    elif W[1] != 0.0:
        roots = [-W[2] / W[1]]
    candidates = [a, b] + [a + width * float(r) for r in roots if 0.0 < r < 1.0]
    return candidates, P, Q


def extremise_cell(entry: Extreme, fn: Callable[[float], RatioPair | None], a: float, b: float,
                   threshold: float = 0.0) -> None:
    """Update ``entry`` with the exact extremes of ``fn`` (a ratio of quadratics) on ``[a, b]``."""
    if b - a < 1e-12:
        return
    ts = a + (b - a) * SAMPLES
    pairs = [fn(float(t)) for t in ts]
    if any(p is None for p in pairs):
        entry.n_failed += 1
        return
    candidates, P, Q = cell_candidates(pairs, ts, a, b)  # type: ignore[arg-type]
    for t in candidates:
        if abs(t) < 1e-12:  # 0/0 at the origin: limit of the homogeneous quadratics
            if abs(Q[0]) > 1e-14:
                entry.update(P[0] / Q[0], np.array([t]))
            continue
        pair = fn(float(t))
        if pair is None:
            entry.n_failed += 1
        elif abs(pair[1]) <= threshold or pair[1] == 0.0:
            entry.n_discarded += 1
        else:
            entry.update(pair[0] / pair[1], np.array([t]))


def exact_ratio_1d(fn: Callable[[float], RatioPair | None], points: list[float],
                   threshold: float = 0.0) -> Extreme:
    """Exact extremes of one piecewise ratio of quadratics (quadratic between ``points``)."""
    entry = Extreme()
    for a, b in itertools.pairwise(points):
        extremise_cell(entry, fn, a, b, threshold)
    return entry


def exact_1d(mpc: HCMPC, ratios: dict[str, Ratio], progress: Progress | None = None) -> Evidence:
    """Exact extremes over ``X1`` of every ratio of a one-dimensional LQ family.

    Each ratio is evaluated by a fresh decomposition on the explicit solvers
    (decompositions are cached by state, so all ratios share each cell's
    evaluations).
    """
    ex = ExplicitSolvers(mpc)
    try:
        points = cells(ex, ratios)
    except PartitionError as err:
        return failed_evidence("exact", ratios, err)
    cache: dict[float, Decomposition] = {}

    def dec(t: float) -> Decomposition:
        if t not in cache:
            cache[t] = Decomposition(ex, np.array([t]))  # type: ignore[arg-type]
        return cache[t]

    ev = Evidence("exact", details={"cells": len(points) - 1})
    for i, (name, ratio) in enumerate(ratios.items()):
        if progress is not None:
            progress(f"exact: {name} over {len(points) - 1} cells", i / len(ratios))
        entry = ev[name]
        fn = lambda t, ratio=ratio: dec(t).ratio(ratio)
        for a, b in itertools.pairwise(points):
            extremise_cell(entry, fn, a, b)
        for side in (entry.inf, entry.sup):
            side.proven = side.available
    ev.n_states = len(cache)
    for d in cache.values():
        ev.failures.extend(d.failures)
    return ev
