"""Exact critical-region partition of a condensed QP with a scalar parameter.

For a one-dimensional state the condensed problem of
:mod:`hcmpc.transcription.condensed` is a multiparametric QP in ``theta = x0``
(Bemporad et al., the paper's a priori example). On each critical region the
active set ``A`` is fixed and the KKT system

.. math:: H U + F\\theta + G_A^\\top \\lambda = 0, \\qquad G_A U = b_A + S_A \\theta

gives ``U`` and ``lambda`` affine in ``theta``; primal feasibility of the
inactive rows and ``lambda >= 0`` bound the region. Walking from the left end
of the domain region by region gives the partition and its breakpoints
exactly (to round-off). :class:`ExplicitSolver` then evaluates the optimiser
from the region laws, with the same interface as the QP backends.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hcmpc.exceptions import SolverError
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import BuiltSolver
from hcmpc.transcription.condensed import CondensedQP


@dataclass(frozen=True)
class Region:
    lo: float
    hi: float
    slope: np.ndarray  # U = slope * theta + offset
    offset: np.ndarray
    active: tuple[int, ...]


def _all_rows(qp: CondensedQP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All inequalities as ``A U <= b + s theta`` (bounds first)."""
    n = qp.n_var
    eye = np.eye(n)
    keep_u, keep_l = np.isfinite(qp.ub), np.isfinite(qp.lb)
    A = np.vstack([eye[keep_u], -eye[keep_l], qp.G])
    b = np.concatenate([qp.ub[keep_u], -qp.lb[keep_l], qp.w])
    s = np.concatenate([np.zeros(keep_u.sum() + keep_l.sum()), qp.S[:, 0]])
    return A, b, s


def feasible_interval(qp: CondensedQP) -> tuple[float, float] | None:
    """Parameters ``theta`` for which the QP is feasible (an interval), or None if empty.

    Two LPs: minimise and maximise ``theta`` subject to the QP's constraints,
    in the sparse stage-wise form of the condensed problem when the QP knows it
    (:class:`~hcmpc.transcription.stage_lp.StageLP`, linear in ``N``), else over
    ``(v, theta)`` with the dense condensed rows.
    """
    if qp.stage_lp is not None:
        return qp.stage_lp.interval()
    from scipy.optimize import linprog

    A, b, s = _all_rows(qp)
    A_ub = np.hstack([A, -s[:, None]])
    ends = []
    for sign in (1.0, -1.0):
        c = np.zeros(qp.n_var + 1)
        c[-1] = sign
        res = linprog(c, A_ub=A_ub, b_ub=b, bounds=(None, None), method="highs")
        if res.status == 2:
            return None
        ends.append(sign * res.fun if res.status == 0 else -sign * np.inf)
    return float(ends[0]), float(ends[1])


class ParametricQP1D:
    """Critical regions of a scalar-parameter condensed QP on ``[lo, hi]``."""

    def __init__(self, qp: CondensedQP, lo: float, hi: float, active_tol: float = 1e-9) -> None:
        if qp.F.shape[1] != 1:
            raise ValueError("ParametricQP1D needs a one-dimensional state")
        if not hi >= lo:
            raise ValueError(f"empty parameter interval [{lo}, {hi}]")
        self.qp = qp
        self.lo, self.hi = float(lo), float(hi)
        self.active_tol = active_tol
        self.A, self.b, self.s = _all_rows(qp)
        self.regions = self._trace()

    @property
    def breakpoints(self) -> np.ndarray:
        """Interior region boundaries."""
        return np.array([r.lo for r in self.regions[1:]])

    def _active_set(self, theta: float) -> tuple[int, ...]:
        import daqp

        qp = self.qp
        rhs = self.b + self.s * theta
        _, _, flag, info = daqp.solve(qp.H, qp.F[:, 0] * theta, self.A, rhs,
                                      np.full(rhs.size, -1e30), primal_tol=1e-12, dual_tol=1e-14)
        if flag != 1:
            raise SolverError(f"parametric QP: DAQP exitflag {flag} at theta = {theta}")
        lam = np.asarray(info["lam"])
        return tuple(int(i) for i in np.nonzero(lam > self.active_tol)[0])

    def _law(self, active: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        qp = self.qp
        n = qp.n_var
        rows = list(active)
        # drop linearly dependent active rows (degenerate vertices)
        kept: list[int] = []
        for r in rows:
            trial = self.A[kept + [r]]
            if np.linalg.matrix_rank(trial, tol=1e-10) == len(kept) + 1:
                kept.append(r)
        GA = self.A[kept]
        m = len(kept)
        K = np.zeros((n + m, n + m))
        K[:n, :n] = qp.H
        K[:n, n:] = GA.T
        K[n:, :n] = GA
        rhs = np.column_stack([np.concatenate([np.zeros(n), self.b[kept]]),
                               np.concatenate([-qp.F[:, 0], self.s[kept]])])
        sol = np.linalg.solve(K, rhs)  # offset and slope in theta, one factorisation
        sol0, sol1 = sol[:, 0], sol[:, 1]
        return sol1[:n], sol0[:n], sol1[n:], sol0[n:], np.array(kept, dtype=int)

    def _interval(self, active: tuple[int, ...]) -> Region:
        U1, U0, L1, L0, kept = self._law(active)
        lo, hi = -np.inf, np.inf
        inactive = np.setdiff1d(np.arange(self.A.shape[0]), kept)
        # A_i (U1 t + U0) <= b_i + s_i t  <=>  a t <= c
        a = self.A[inactive] @ U1 - self.s[inactive]
        c = self.b[inactive] - self.A[inactive] @ U0
        # lambda: L1 t + L0 >= 0  <=>  -L1 t <= L0
        a = np.concatenate([a, -L1])
        c = np.concatenate([c, L0])
        scale = 1e-12 * max(1.0, abs(self.lo), abs(self.hi))
        up, down = a > 1e-13, a < -1e-13
        if up.any():
            hi = min(hi, float(np.min(c[up] / a[up])) + scale)
        if down.any():
            lo = max(lo, float(np.max(c[down] / a[down])) - scale)
        return Region(lo, hi, U1, U0, tuple(int(k) for k in kept))

    def _region_at(self, theta: float, step: float, limit: float) -> tuple[float, Region]:
        """The region containing ``theta``, nudging right when the identified active set is stale.

        Just past a boundary a multiplier can still exceed the activity
        tolerance; the law of that set then does not contain ``theta`` and the
        point is moved further right (a skipped sliver is caught by the gap check).
        """
        base = theta
        for k in range(8):
            region = self._interval(self._active_set(theta))
            if region.lo - 0.1 * step <= theta <= region.hi + 0.1 * step:
                return theta, region
            theta = min(base + step * 10.0 ** (k + 1), limit)
        raise SolverError(f"parametric QP: no consistent critical region near theta = {base}")

    def _trace(self) -> list[Region]:
        width = max(self.hi - self.lo, 1e-12)
        step = 1e-9 * width
        regions: list[Region] = []
        theta = self.lo + step if self.hi > self.lo else self.lo
        while True:
            theta, region = self._region_at(theta, step, self.hi)
            lo = max(region.lo, self.lo)
            hi = min(region.hi, self.hi)
            if regions:
                prev_hi = regions[-1].hi
                if lo > prev_hi + 10 * step:
                    # a region narrower than the step was jumped over: look between
                    theta = 0.5 * (prev_hi + lo)
                    if theta - prev_hi < 1e-14 * width:
                        raise SolverError("parametric QP: could not resolve a tiny region")
                    continue
                lo = prev_hi
            regions.append(Region(lo, hi, region.slope, region.offset, region.active))
            if hi >= self.hi - step:
                regions[-1] = Region(lo, self.hi, region.slope, region.offset, region.active)
                return regions
            theta = hi + step
            if len(regions) > 10000:
                raise SolverError("parametric QP: more than 10000 regions")

    def optimizer(self, theta: float) -> np.ndarray:
        """``U*(theta)`` from the region law."""
        if theta < self.lo - 1e-9 or theta > self.hi + 1e-9:
            raise ValueError(f"theta = {theta} outside [{self.lo}, {self.hi}]")
        idx = int(np.searchsorted(self.breakpoints, theta, side="right"))
        region = self.regions[idx]
        return region.slope * theta + region.offset


class ExplicitSolver(BuiltSolver):
    """Explicit (region-law) solver of a scalar-state QP, with a QP fallback.

    Inside ``[lo, hi]`` the optimiser comes from the critical-region laws of
    :class:`ParametricQP1D`; outside it the wrapped QP solver is called.
    """

    backend_name = "explicit"

    def __init__(self, qp_solver: BuiltSolver, lo: float, hi: float) -> None:
        self.problem = qp_solver.problem
        self.fallback = qp_solver
        self.pqp = ParametricQP1D(qp_solver.qp, lo, hi)  # type: ignore[attr-defined]
        self._maps: dict[int, tuple[np.ndarray, ...]] = {}

    @property
    def breakpoints(self) -> np.ndarray:
        return self.pqp.breakpoints

    def _region_maps(self, idx: int) -> tuple[np.ndarray, ...]:
        """States, inputs and value of region ``idx`` as functions of ``theta``.

        With ``v = s theta + o`` the prediction maps give ``x_j`` and ``u_j``
        affine in ``theta`` and the value ``c2 theta^2 + c1 theta + c0``.
        """
        if idx not in self._maps:
            qp = self.pqp.qp
            region = self.pqp.regions[idx]
            s, o = region.slope, region.offset
            e = np.ones(1)
            Hs, Ho = qp.H @ s, qp.H @ o
            F = qp.F[:, 0]
            coef = np.array([0.5 * s @ Hs + F @ s + qp.Y[0, 0], s @ Ho + F @ o, 0.5 * o @ Ho])
            # x_j = (Phi_j + Gamma_j s) theta + Gamma_j o, u_j = (Psi_j + Theta_j s) theta + Theta_j o
            self._maps[idx] = (qp.states(e, s), qp.states(0 * e, o), qp.inputs(e, s),
                               qp.inputs(0 * e, o), coef)
        return self._maps[idx]

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        theta = float(x0[0])
        if not self.pqp.lo <= theta <= self.pqp.hi:
            return self.fallback._solve(x0, warm_start)
        start = time.perf_counter()
        idx = int(np.searchsorted(self.pqp.breakpoints, theta, side="right"))
        xs, x0s, us, u0s, coef = self._region_maps(idx)
        return Solution(
            status=Status.OPTIMAL, value=float((coef[0] * theta + coef[1]) * theta + coef[2]),
            inputs=us * theta + u0s, states=xs * theta + x0s, stage_costs=np.zeros(0),
            solve_time=time.perf_counter() - start, iterations=0, raw_status="region law",
            problem=self.problem.name, x0=x0,
        )
