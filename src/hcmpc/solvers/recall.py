"""Active-set recall: the exact KKT point of a guessed active set, verified, in O(N) per call.

In a closed loop the active set of the previous solution is usually the
active set of the next one. For a :class:`~hcmpc.transcription.condensed.CondensedQP`
with all inequalities written as ``A v <= b + S_b x0`` (upper bounds, lower
bounds, then the rows of ``G``), the KKT point of an active set ``W`` is

.. math::

    D_{WW} \\lambda_W = -s_W(x_0), \\qquad s(x_0) = b + S_b x_0 - A v_f(x_0),
    \\qquad v = v_f(x_0) - H^{-1} A_W^\\top \\lambda_W,

with the unconstrained minimiser ``v_f = -H^{-1} F x0`` and the dual Hessian
``D = A H^{-1} A^T``. It is the QP's optimum exactly when ``lambda_W >= 0``
and the slacks ``s + D_{:W} lambda_W >= 0`` (convexity). With ``D``, the
slack map and the prediction maps of ``x_j`` and ``u_j`` precomputed, one
call costs ``O(m (nx + |W|))`` for ``m`` rows, i.e. linear in ``N`` rather
than the ``O(m n)`` of an active-set iteration on the dense QP. The value is
``x0' P0 x0 + lambda_W' D_WW lambda_W / 2`` (dual side, ``P0 = Y - F'H^{-1}F/2``),
which the solution check compares with the cost of the returned trajectory.
When the guess is not optimal the caller solves the QP (DAQP).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dgesv as _lapack_gesv

from hcmpc.transcription.condensed import CondensedQP

#: recall data is built only up to this many inequality rows (``D`` is ``m x m``)
MAX_ROWS = 2500
#: relative tolerances of the primal (slack) and dual (multiplier sign) tests
PRIMAL_TOL = 1e-10
DUAL_TOL = 1e-10
#: region laws kept per recall object (the most recent active sets)
LAWS = 8


def _gesv(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """LAPACK ``dgesv`` (no input checks: ``numpy.linalg.solve`` costs more than the solve)."""
    _, piv, x, info = _lapack_gesv(a, b)
    return x, piv, int(info)


@dataclass(frozen=True)
class Recalled:
    """The verified KKT point of a recalled active set."""

    states: np.ndarray
    inputs: np.ndarray
    value: float
    active: np.ndarray  # bool over all rows (see ActiveSetRecall.rows)


class ActiveSetRecall:
    """Precomputed maps of one condensed QP (see the module docstring).

    Parameters
    ----------
    qp : CondensedQP
    """

    def __init__(self, qp: CondensedQP) -> None:
        n, nx = qp.n_var, qp.F.shape[1]
        self.ub_idx = np.flatnonzero(np.isfinite(qp.ub))
        self.lb_idx = np.flatnonzero(np.isfinite(qp.lb))
        eye = np.eye(n)
        A = np.vstack([eye[self.ub_idx], -eye[self.lb_idx], qp.G])
        self.m = int(A.shape[0])
        self.b0 = np.concatenate([qp.ub[self.ub_idx], -qp.lb[self.lb_idx], qp.w])
        Sb = np.vstack([np.zeros((self.ub_idx.size + self.lb_idx.size, nx)), qp.S])
        L = sla.cholesky(qp.H, lower=True)
        M = sla.solve_triangular(L, A.T, lower=True)  # L^{-1} A^T
        D = M.T @ M
        W = sla.solve_triangular(L, M, lower=True, trans="T")  # H^{-1} A^T
        Kf = -sla.cho_solve((L, True), qp.F)  # v_f = Kf x0
        C = Sb - A @ Kf  # free slacks s_f = b0 + C x0
        self.P0 = qp.Y + 0.5 * (qp.F.T @ Kf)
        N1, N = qp.Phi.shape[0], qp.Psi.shape[0]
        self.N, self.nx, self.nu = N, nx, qp.Psi.shape[1]
        Gam = qp.Gamma.reshape(N1 * nx, n)
        The = qp.Theta.reshape(N * self.nu, n)
        # one stacked map y = offset + Z0 x0 - lam' ZWt[W]: slacks, states, inputs
        self.Z0 = np.vstack([C, qp.Phi.reshape(N1 * nx, nx) + Gam @ Kf,
                             qp.Psi.reshape(N * self.nu, nx) + The @ Kf])
        # stored transposed, so the rows of an active set are one contiguous gather;
        # its first m columns are -D (symmetric)
        self.ZWt = np.ascontiguousarray(np.hstack([-D, W.T @ Gam.T, W.T @ The.T]))
        self.offset = np.concatenate([self.b0, np.zeros(N1 * nx + N * self.nu)])
        self._b_scale = float(np.abs(self.b0).max(initial=0.0))
        self._S_scale = float(np.abs(Sb).max(initial=0.0))
        self._x_end = self.m + N1 * nx
        self._laws: dict[bytes, tuple | None] = {}

    @staticmethod
    def affordable(qp: CondensedQP) -> bool:
        """Whether the recall data of ``qp`` stays within :data:`MAX_ROWS` rows."""
        rows = int(np.isfinite(qp.ub).sum() + np.isfinite(qp.lb).sum()) + qp.G.shape[0]
        return rows <= MAX_ROWS

    def solve(self, x0: np.ndarray, active: np.ndarray) -> Recalled | None:
        """The KKT point of ``active`` at ``x0`` if it is optimal, else ``None``.

        The KKT point is affine in ``x0`` for a fixed active set (the region law of an
        explicit MPC): the law of each recent active set is kept (:data:`LAWS`), so the
        common closed-loop step is two matrix-vector products and two tests.
        """
        key = active.tobytes()
        law = self._laws.get(key)
        if law is None:
            if key in self._laws:
                return None  # singular: linearly dependent active rows
            law = self._law(active)
            if len(self._laws) >= LAWS:
                self._laws.pop(next(iter(self._laws)))
            self._laws[key] = law
            if law is None:
                return None
        Y, L, y0, l0, V, v, c, act = law
        if L is not None:
            lam = L @ x0
            lam += l0
            values = lam.tolist()
            if not min(values) >= -DUAL_TOL * (1.0 + max(map(abs, values))):
                return None  # a negative (or NaN) multiplier: not optimal
        y = Y @ x0
        y += y0
        scale = 1.0 + self._b_scale + self._S_scale * max(map(abs, x0.tolist()))
        if not float(y[: self.m].min(initial=0.0)) >= -PRIMAL_TOL * scale:
            return None
        value = float(x0 @ (V @ x0) + v @ x0 + c)
        return Recalled(y[self.m : self._x_end].reshape(self.N + 1, self.nx),
                        y[self._x_end :].reshape(self.N, self.nu), value, act)

    def _law(self, active: np.ndarray) -> tuple | None:
        """``(Y, L, y0, l0, V, v, c, active)``: ``y = Y x0 + y0`` (slacks, states, inputs),
        ``lambda = L x0 + l0`` and the value ``x0'V x0 + v'x0 + c``; None if singular."""
        idx = np.flatnonzero(active)
        act = np.array(active, dtype=bool)
        act.setflags(write=False)
        if not idx.size:
            return self.Z0, None, self.offset, None, self.P0, np.zeros(self.nx), 0.0, act
        rows = self.ZWt[idx]
        D_AA = rows[:, idx]  # holds -D_AA: D_AA lam = -s_A
        Z0_A, off_A = self.Z0[idx], self.offset[idx]
        try:
            sol = np.linalg.solve(D_AA, np.column_stack([Z0_A, off_A]))
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(sol)):
            return None
        L, l0 = sol[:, :-1], sol[:, -1]
        Y = self.Z0 - rows.T @ L
        y0 = self.offset - rows.T @ l0
        V = self.P0 - 0.5 * (L.T @ Z0_A)
        V = 0.5 * (V + V.T)
        v = -0.5 * (L.T @ off_A + Z0_A.T @ l0)
        c = -0.5 * float(l0 @ off_A)
        return (np.ascontiguousarray(Y), np.ascontiguousarray(L), y0, l0, V, v, c, act)
