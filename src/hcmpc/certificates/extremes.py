"""Extrema of the pointwise ratios over a set of states.

Three methods, all returning :class:`Extremes`:

* :func:`exact_1d` — one-dimensional linear-quadratic problems (the paper's
  a priori example): every ratio is a ratio of quadratics on each cell of the
  composite critical-region partition, so its extrema lie at cell ends or at
  stationary points, which are found exactly. A grid would miss kinks (for
  (5,3) the worst alpha sits on a region boundary).
* :func:`sampled` — Sobol points over ``X1`` refined by local search around
  the worst samples (higher dimension; labelled ``sampled``).
* :func:`over_points` — a given list of states (a closed-loop trajectory).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from hcmpc.certificates.decomposition import PointwiseDecomposition, Ratio, decompose
from hcmpc.certificates.mpqp import ExplicitSolver, feasible_interval
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.sets.polyhedral import Box

RatioFn = Callable[[PointwiseDecomposition], Ratio | None]


@dataclass
class Extreme:
    """Running inf/sup of one ratio with the states attaining them."""

    inf: float = np.inf
    inf_state: np.ndarray | None = None
    sup: float = -np.inf
    sup_state: np.ndarray | None = None
    n_states: int = 0
    n_discarded: int = 0
    n_failed: int = 0

    def update(self, value: float, state: np.ndarray) -> None:
        self.n_states += 1
        if value < self.inf:
            self.inf, self.inf_state = value, np.array(state, dtype=float)
        if value > self.sup:
            self.sup, self.sup_state = value, np.array(state, dtype=float)

    @property
    def empty(self) -> bool:
        return self.n_states == 0


@dataclass
class Extremes:
    """Extremes of every named ratio, plus bookkeeping."""

    method: str
    ratios: dict[str, Extreme] = field(default_factory=dict)
    n_states: int = 0
    failures: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> Extreme:
        return self.ratios[name]


def _record(ext: Extremes, ratios: dict[str, RatioFn], d: PointwiseDecomposition,
            threshold: float, x_for_limit: float | None = None) -> None:
    for name, fn in ratios.items():
        entry = ext.ratios.setdefault(name, Extreme())
        pair = fn(d)
        if pair is None:
            entry.n_failed += 1
            continue
        num, den = pair
        if not np.isfinite(num) or not np.isfinite(den):
            entry.n_failed += 1
            continue
        if abs(den) < threshold:
            entry.n_discarded += 1
            continue
        entry.update(num / den, d.x)


def over_points(mpc: HCMPC, states: Iterable[np.ndarray], ratios: dict[str, RatioFn],
                threshold: float = 1e-5, method: str = "trajectory", with_lcss: bool = False,
                hc_solutions: list | None = None) -> tuple[Extremes, list[PointwiseDecomposition]]:
    """Extremes over given states (skipping the origin and infeasible states)."""
    ext = Extremes(method)
    decs = []
    for i, x in enumerate(states):
        x = np.asarray(x, dtype=float)
        hc = None if hc_solutions is None else hc_solutions[i]
        hc_next = None
        # reuse the closed loop's solve at x_{k+1} when the plant was nominal
        if (hc is not None and hc_solutions is not None and i + 1 < len(hc_solutions)
                and np.allclose(hc_solutions[i + 1].x0, hc.states[1], rtol=0, atol=1e-12)):
            hc_next = hc_solutions[i + 1]
        try:
            d = decompose(mpc, x, hc=hc, with_lcss=with_lcss, hc_next=hc_next)
        except HCMPCError as err:
            ext.failures.append(str(err))
            continue
        ext.n_states += 1
        ext.failures.extend(d.failures)
        decs.append(d)
        _record(ext, ratios, d, threshold)
    for name in ratios:
        ext.ratios.setdefault(name, Extreme())
    return ext, decs


# --- exact, one-dimensional -----------------------------------------------------------------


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


def _merge(points: Iterable[float], tol: float = 1e-11) -> list[float]:
    out: list[float] = []
    for p in sorted(points):
        if not out or p - out[-1] > tol:
            out.append(p)
    return out


def _range(f: Callable[[float], float], pieces: list[float]) -> tuple[float, float]:
    """Range of a continuous piecewise-affine ``f`` (extremes at piece ends)."""
    values = [f(p) for p in pieces]
    return min(values), max(values)


class _ExactContext:
    """Explicit solvers for every problem the decomposition reads, and the cell partition."""

    def __init__(self, mpc: HCMPC, with_c2: bool, with_lcss: bool) -> None:
        X1 = mpc.problem.X1
        if not (isinstance(X1, Box) and X1.dim == 1 and X1.is_bounded and mpc.problem.nx == 1):
            raise ValueError("exact_1d needs a one-dimensional state and a bounded box X1")
        lo, hi = float(X1.lower[0]), float(X1.upper[0])
        N, Nt = mpc.N, mpc.Ntilde
        explicit = HCMPC.__new__(HCMPC)
        explicit.problem, explicit.options = mpc.problem, mpc.options
        explicit.backend = explicit.aux_backend = "explicit"
        explicit._cache = {}
        self.mpc = explicit

        def install(key: tuple, solver, a: float, b: float) -> ExplicitSolver | None:
            """Explicit solver on ``[a, b]`` clipped to where the QP is feasible.

            Outside the feasible interval the QP fallback reports infeasibility,
            and the ratios there count as failed evaluations.
            """
            feasible = feasible_interval(solver.qp)
            if feasible is None or feasible[0] > b or feasible[1] < a:
                return None
            a, b = max(a, feasible[0]), min(b, feasible[1])
            sol = ExplicitSolver(solver, a, b)
            explicit._cache[("explicit", *key)] = sol
            return sol

        def breaks(solver: ExplicitSolver | None) -> list[float]:
            return [] if solver is None else list(solver.breakpoints)

        feasible = feasible_interval(mpc.solver.qp)  # type: ignore[attr-defined]
        if feasible is None or feasible[0] > lo + 1e-9 or feasible[1] < hi - 1e-9:
            raise ConfigError(
                "sets.X1", f"{mpc.solver.problem.name} is infeasible on part of X1 = [{lo}, {hi}] "
                f"(feasible for x0 in {feasible}); a priori certificates need X1 control "
                "invariant (Assumption 2)")
        hc = install(("hc", N, Nt), mpc.solver, lo, hi)
        assert hc is not None
        explicit.solver = hc
        tail = install(("hc", Nt, Nt), mpc.tail(), lo, hi)
        aux = [tail, install(("uc", Nt - 1), mpc.uc(Nt - 1), lo, hi),
               install(("uc", Nt), mpc.uc(Nt), lo, hi)]
        aux_breaks = [b for s in aux for b in breaks(s)]

        def traj(solver, n):
            return lambda t: float(solver.solve(np.array([t])).states[n][0])

        ends = [lo, hi]
        B0 = _merge(ends + list(hc.breakpoints))
        x_next = traj(hc, 1)
        B1 = _merge(B0 + _preimage(x_next, B0, hc.breakpoints))
        x_s = traj(hc, N - Nt + 1)
        Bs = _merge(B0 + _preimage(x_s, B0, aux_breaks))
        x_p = lambda t: float(hc.solve(np.array([x_next(t)])).states[N - Nt][0])
        Bp = _merge(B1 + _preimage(x_p, B1, aux_breaks))
        cells = Bs + Bp
        if with_c2:
            short = aux[1]
            assert short is not None  # V_{Nt-1} is feasible on X1 when X1 is invariant
            for n in range(1, Nt):
                y_n = lambda t, n=n: float(short.solve(np.array([x_s(t)])).states[n][0])
                a, b = _range(y_n, Bs)
                # the feasible set of V_M is an interval containing X1 and the range of y_n
                solver = install(("uc", Nt - n), mpc.uc(Nt - n), min(a, lo), max(b, hi))
                cells += _preimage(y_n, Bs, breaks(solver))
        if with_lcss:
            cells += [b for s in aux[:2] for b in breaks(s)]
            for n in range(Nt + 1, N + 1):
                solver = install(("hc", n, Nt), mpc.hc(n, Nt), lo, hi)
                z_n = traj(hc, N - n)
                cells += _preimage(z_n, B0, breaks(solver))
        self.cells = _merge(c for c in cells + [0.0] if lo <= c <= hi)


def cell_candidates(pairs: list[Ratio], ts: np.ndarray, a: float, b: float) -> tuple[
    list[float], np.ndarray, np.ndarray
]:
    """Candidate extremisers of ``P/Q`` on ``[a, b]`` from three interior samples.

    ``P`` and ``Q`` are quadratics on the cell, fitted in the local coordinate
    ``s = (t - a) / (b - a)`` so that narrow cells stay well conditioned; the
    candidates are the ends and the real roots of ``P'Q - PQ'`` (degree <= 2)
    inside the cell. Returns the candidates in ``t`` and ``P, Q`` in ``s``.
    """
    width = b - a
    s = (ts - a) / width
    P = np.polyfit(s, np.array([p[0] for p in pairs]), 2)
    Q = np.polyfit(s, np.array([p[1] for p in pairs]), 2)
    W: np.ndarray = np.polysub(np.polymul(np.polyder(P), Q), np.polymul(P, np.polyder(Q)))
    scale = max(1e-300, float(np.max(np.abs(W)))) if W.size else 1.0
    W = np.trim_zeros(np.where(np.abs(W) < 1e-12 * scale, 0.0, W), "f")
    candidates = [a, b]
    if W.size > 1:
        candidates += [a + width * float(r.real) for r in np.roots(W)
                       if abs(r.imag) < 1e-10 and 0.0 < r.real < 1.0]
    return candidates, P, Q


def _extremise_cell(entry: Extreme, fn: Callable[[float], Ratio | None], a: float, b: float,
                    threshold: float) -> None:
    """Update ``entry`` with the exact extremes of ``fn`` (a ratio of quadratics) on ``[a, b]``."""
    if b - a < 1e-12:
        return
    ts = a + (b - a) * np.array([0.2, 0.5, 0.8])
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
        elif abs(pair[1]) < threshold:
            entry.n_discarded += 1
        else:
            entry.update(pair[0] / pair[1], np.array([t]))


def exact_ratio_1d(fn: Callable[[float], Ratio | None], cells: list[float],
                   threshold: float = 0.0) -> Extreme:
    """Exact extremes of one piecewise ratio of quadratics (quadratic on each cell)."""
    entry = Extreme()
    for a, b in itertools.pairwise(cells):
        _extremise_cell(entry, fn, a, b, threshold)
    return entry


def _at(fn: RatioFn, dec: Callable[[float], PointwiseDecomposition], t: float) -> Ratio | None:
    return fn(dec(t))


def exact_1d(mpc: HCMPC, ratios: dict[str, RatioFn], threshold: float = 0.0,
             with_c2: bool = True, with_lcss: bool = False) -> Extremes:
    """Exact extremes over ``X1`` of a one-dimensional linear-quadratic family.

    On each cell of the composite partition the numerator ``P`` and the
    denominator ``Q`` of a ratio are quadratics (fitted from three interior
    evaluations, exact up to round-off); the candidates are the cell ends and
    the real roots of ``P'Q - PQ'`` inside the cell, each evaluated by a fresh
    decomposition. At the origin (``0/0``) the limit of the homogeneous
    quadratics is used.
    """
    ctx = _ExactContext(mpc, with_c2, with_lcss)
    explicit = ctx.mpc
    cache: dict[float, PointwiseDecomposition] = {}

    def dec(t: float) -> PointwiseDecomposition:
        if t not in cache:
            cache[t] = decompose(explicit, np.array([t]), with_c2=with_c2, with_lcss=with_lcss)
        return cache[t]

    ext = Extremes("exact")
    for name in ratios:
        ext.ratios[name] = Extreme()
    for a, b in itertools.pairwise(ctx.cells):
        for name, fn in ratios.items():
            # decompositions are cached by state, so all ratios share each cell's evaluations
            _extremise_cell(ext.ratios[name], partial(_at, fn, dec), a, b, threshold)
    ext.n_states = len(cache)
    return ext


# --- sampled, any dimension -----------------------------------------------------------------


def _bounding_box(mpc: HCMPC) -> tuple[np.ndarray, np.ndarray]:
    X1 = mpc.problem.X1
    parts = getattr(X1, "parts", (X1,))
    lower = np.full(mpc.problem.nx, -np.inf)
    upper = np.full(mpc.problem.nx, np.inf)
    for p in parts:
        if isinstance(p, Box):
            lower = np.maximum(lower, p.lower)
            upper = np.minimum(upper, p.upper)
        elif p.is_affine and not p.links_previous:
            from scipy.optimize import linprog

            rows = p.affine_rows()
            for i in range(mpc.problem.nx):
                for sign, target in ((1.0, upper), (-1.0, lower)):
                    c = np.zeros(mpc.problem.nx)
                    c[i] = -sign
                    res = linprog(c, A_ub=rows.E, b_ub=rows.e, bounds=(None, None))
                    if res.status == 0:
                        val = -res.fun * sign
                        target[i] = min(target[i], val) if sign > 0 else max(target[i], val)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError("sampled certification needs X1 bounded in every state direction")
    return lower, upper


def sample_states(mpc: HCMPC, n_samples: int, seed: int = 0) -> np.ndarray:
    """Sobol points over ``X1`` (bounding box, then membership test)."""
    from scipy.stats import qmc

    lower, upper = _bounding_box(mpc)
    sampler = qmc.Sobol(d=mpc.problem.nx, scramble=True, seed=seed)
    m = int(np.ceil(np.log2(max(2, 4 * n_samples))))
    points = qmc.scale(sampler.random_base2(m), lower, upper)
    X1 = mpc.problem.X1
    inside = [p for p in points if X1.contains(p)]
    return np.array(inside[:n_samples])


def sampled(mpc: HCMPC, ratios: dict[str, RatioFn], n_samples: int = 256, threshold: float = 1e-5,
            refine: tuple[str, ...] = (), refine_starts: int = 3, seed: int = 0,
            with_lcss: bool = False) -> Extremes:
    """Extremes over Sobol samples of ``X1``, optionally refined by local search.

    Refinement runs Nelder-Mead from the ``refine_starts`` worst samples of
    each ratio named in ``refine`` (minimising for the inf, maximising for
    the sup), penalising states outside ``X1`` or infeasible.
    """
    from scipy.optimize import minimize

    states = sample_states(mpc, n_samples, seed)
    ext, decs = over_points(mpc, states, ratios, threshold, method="sampled", with_lcss=with_lcss)
    X1 = mpc.problem.X1

    def value(x: np.ndarray, fn: RatioFn) -> float | None:
        if not X1.contains(x):
            return None
        try:
            d = decompose(mpc, x, with_lcss=with_lcss)
        except HCMPCError:
            return None
        pair = fn(d)
        if pair is None or abs(pair[1]) < threshold:
            return None
        return pair[0] / pair[1]

    for name in refine:
        fn = ratios[name]
        pairs = [(fn(d), d.x) for d in decs]
        scored = [(p[0] / p[1], x) for p, x in pairs if p is not None and abs(p[1]) >= threshold]
        for sign in (1.0, -1.0):  # +1: inf, -1: sup
            starts = sorted(scored, key=lambda s: sign * s[0])[:refine_starts]
            def objective(x: np.ndarray, fn: RatioFn = fn, sign: float = sign) -> float:
                v = value(x, fn)
                return 1e6 if v is None else sign * v  # infeasible or outside X1: rejected

            for _, x_start in starts:
                res = minimize(
                    objective, x_start, method="Nelder-Mead",
                    options={"maxfev": 60 * mpc.problem.nx, "xatol": 1e-6, "fatol": 1e-9},
                )
                v = value(res.x, fn)
                if v is not None:
                    ext.ratios[name].update(v, res.x)
                    ext.n_states += 1
    return ext
