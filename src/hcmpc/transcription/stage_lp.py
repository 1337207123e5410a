"""Sparse stage-wise feasibility LPs of a linear problem with affine constraints.

The constraints of eq:VN_Ntilde for linear dynamics, written in the
variables ``z = (x_0, x_1, .., x_N, u_0, .., u_{N-1})``:

.. math::

    x_{j+1} - A x_j - B u_j = 0, \\qquad H_u u_j \\le h_u, \\qquad
    E^{prev}_j x_{j-1} + E_j x_j \\le e_j,

a sparse LP with ``O(N)`` non-zeros that HiGHS solves in milliseconds at any
horizon, where the dense condensed rows cost ``O(N^2)``. Used to confirm and
locate infeasibility (:func:`~hcmpc.transcription.condensed.first_infeasible_stage`)
and, by exact Fourier-Motzkin elimination along the chain instead of LPs, for
the feasible interval of a scalar-state problem
(:func:`~hcmpc.certificates.bounds.mpqp.feasible_interval`).
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.base import AffineRows
from hcmpc.sets.polyhedral import Box


class StageLP:
    """The sparse constraint rows of one linear, affinely constrained problem.

    Parameters
    ----------
    problem : OptimalControlProblem
        Linear dynamics and an affine schedule.
    """

    def __init__(self, problem: OptimalControlProblem) -> None:
        dyn = problem.dynamics
        if not (isinstance(dyn, LinearDynamics) and problem.schedule.is_affine):
            raise TypeError("StageLP needs linear dynamics and affine constraints")
        self.problem = problem
        self.A, self.B = dyn.A, np.asarray(dyn.B, dtype=float)
        N, nx, nu = problem.N, problem.nx, problem.nu
        self.N, self.nx, self.nu = N, nx, nu
        self.n = (N + 1) * nx + N * nu
        poly = problem.inputs.as_polytope() if isinstance(problem.inputs, Box) \
            else problem.inputs
        keep = np.isfinite(poly.h)
        self.Hu, self.hu = poly.H[keep], poly.h[keep]
        # (first state index a, length L, rows) of each constrained segment: x_a .. x_{a+L-1}
        self.segments: list[tuple[int, int, AffineRows, str]] = []
        start = 1
        for seg in problem.schedule.segments:
            if seg.constraint is not None:
                self.segments.append((start, seg.length, seg.constraint.affine_rows(),
                                      seg.label or "X"))
            start += seg.length

    @cached_property
    def _rows(self) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray, np.ndarray, list[str]]:
        """``A_eq``, ``A_ub``, ``b_ub``, the stage of each row and its label (built on use)."""
        N, nx, nu = self.N, self.nx, self.nu
        Z = (N + 1) * nx  # the inputs start here
        eye_x = sp.identity(nx, format="csr")
        A_eq = sp.hstack([
            sp.kron(sp.eye(N, N + 1, k=1), eye_x) - sp.kron(sp.eye(N, N + 1), self.A),
            -sp.kron(sp.identity(N), self.B)], format="csr")
        Hu, hu = self.Hu, self.hu
        # input rows of u_j count for the states x_{j+1} on
        blocks = [sp.hstack([sp.csr_matrix((N * hu.size, Z)), sp.kron(sp.identity(N), Hu)])]
        rhs = [np.tile(hu, N)]
        stage = [np.repeat(np.arange(1, N + 1), hu.size)]
        labels = ["U"] * (N * hu.size)
        for a, L, aff, label in self.segments:
            rows = sp.kron(sp.eye(L, N + 1, k=a), aff.E)
            if aff.links_previous:
                rows = rows + sp.kron(sp.eye(L, N + 1, k=a - 1), aff.E_prev)
            blocks.append(sp.hstack([rows, sp.csr_matrix((L * aff.count, N * nu))]))
            rhs.append(np.tile(aff.e, L))
            stage.append(np.repeat(np.arange(a, a + L), aff.count))
            labels += [label] * (L * aff.count)
        return (A_eq, sp.vstack(blocks, format="csr"), np.concatenate(rhs),
                np.concatenate(stage), labels)

    def feasible(self, x0: np.ndarray, upto: int | None = None) -> bool:
        """Whether some admissible inputs keep ``x_1 .. x_upto`` (default all) feasible."""
        A_eq, A_ub, b_ub, stage, _ = self._rows
        keep = stage <= (self.N if upto is None else upto)
        bounds: list[tuple[float | None, float | None]] = [(None, None)] * self.n
        bounds[: self.nx] = [(float(v), float(v)) for v in np.asarray(x0, dtype=float)]
        from scipy.optimize import linprog

        res = linprog(np.zeros(self.n), A_ub=A_ub[keep] if keep.any() else None,
                      b_ub=b_ub[keep] if keep.any() else None, A_eq=A_eq,
                      b_eq=np.zeros(A_eq.shape[0]), bounds=bounds, method="highs")
        return res.status != 2

    def first_infeasible_stage(self, x0: np.ndarray) -> tuple[int, list[str]] | None:
        """Smallest ``j`` with ``x_1 .. x_j`` infeasible, and the labels of its rows, or None."""
        if self.feasible(x0):
            return None
        lo, hi = 0, self.N  # feasible(lo) (no rows), not feasible(hi)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self.feasible(x0, mid):
                lo = mid
            else:
                hi = mid
        _, _, _, stage, row_labels = self._rows
        labels = sorted({row_labels[i] for i in np.flatnonzero(stage == hi)
                         if row_labels[i] != "U"})
        return hi, labels or ["U"]

    def interval(self) -> tuple[float, float] | None:
        """The initial states of a scalar-state problem for which it is feasible, or None.

        Exact Fourier-Motzkin elimination of ``x_N, .., x_1`` along the chain
        (every row involves at most ``x_{j-1}`` and ``x_j``), no LP: with
        ``x_j - a x_{j-1}`` in the interval ``B U``, the feasible set
        ``F_{j-1}`` of ``x_{j-1}`` follows from ``F_j`` and the rows on
        ``(x_{j-1}, x_j)`` by pairing every lower with every upper bound of ``x_j``.
        """
        if self.nx != 1:
            raise ValueError("interval() needs a one-dimensional state")
        a = float(self.A[0, 0])
        b_lo, b_hi = self._input_range()
        rows_at: dict[int, list[tuple[float, float, float]]] = {}
        for start, L, aff, _ in self.segments:
            rows = [(float(p), float(q), float(r))
                    for p, q, r in zip(aff.E_prev[:, 0], aff.E[:, 0], aff.e)]
            for j in range(start, start + L):
                rows_at[j] = rows
        dynamics = [(-a, 1.0, b_hi), (a, -1.0, -b_lo)]  # b_lo <= x_j - a x_{j-1} <= b_hi
        lo, hi = -math.inf, math.inf  # F_N
        for j in range(self.N, 0, -1):
            rows = dynamics + rows_at.get(j, [])  # p x_{j-1} + q x_j <= r
            if hi < math.inf:
                rows.append((0.0, 1.0, hi))
            if lo > -math.inf:
                rows.append((0.0, -1.0, -lo))
            bounds = _eliminate(rows)
            if bounds is None:
                return None
            lo, hi = bounds
        return lo, hi

    def _input_range(self) -> tuple[float, float]:
        """``[min B u, max B u]`` over ``U`` (scalar state)."""
        b = self.B[0]
        inputs = self.problem.inputs
        if isinstance(inputs, Box):
            ends = np.stack([b * inputs.lower, b * inputs.upper])
            return float(ends.min(axis=0).sum()), float(ends.max(axis=0).sum())
        out = []
        for sign in (1.0, -1.0):
            from scipy.optimize import linprog

            res = linprog(sign * b, A_ub=self.Hu, b_ub=self.hu, bounds=(None, None),
                          method="highs")
            out.append(sign * float(res.fun))
        return out[0], out[1]


def _eliminate(rows: list[tuple[float, float, float]]) -> tuple[float, float] | None:
    """Interval of ``x`` such that some ``y`` satisfies ``p x + q y <= r`` for all rows.

    ``None`` if it is empty. Pure Python: a handful of rows per stage.
    """
    lower = [(p, q, r) for p, q, r in rows if q < 0.0]
    upper = [(p, q, r) for p, q, r in rows if q > 0.0]
    # pairs (k lower, l upper): q_l (p_k x + q_k y) - q_k (p_l x + q_l y) <= q_l r_k - q_k r_l
    single = [(p, r) for p, q, r in rows if q == 0.0]
    single += [(ql * pk - qk * pl, ql * rk - qk * rl)
               for pk, qk, rk in lower for pl, ql, rl in upper]
    lo, hi = -math.inf, math.inf
    for alpha, gamma in single:
        scale = 1.0 + abs(gamma)
        if abs(alpha) <= 1e-14 * scale:
            if gamma < -1e-12 * scale:
                return None  # 0 <= gamma violated: no x works
        elif alpha > 0.0:
            hi = min(hi, gamma / alpha)
        else:
            lo = max(lo, gamma / alpha)
    if lo > hi + 1e-12 * (1.0 + abs(lo) + abs(hi)):
        return None
    return (lo, hi) if lo <= hi else (0.5 * (lo + hi), 0.5 * (lo + hi))
