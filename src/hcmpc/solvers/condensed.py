"""Condensed QP of a linear-quadratic problem, parametric in the initial state.

With ``U = [u_0; ..; u_{N-1}]`` and ``x_j = Phi_j x0 + Gamma_j U`` the problem
eq:VN_Ntilde (or eq:VN) becomes the multiparametric QP

.. math::

    V(x_0) = \\min_U \\tfrac12 U^\\top H U + x_0^\\top F^\\top U + x_0^\\top Y x_0
    \\quad \\text{s.t.}\\quad lb \\le U \\le ub,\\; G U \\le w + S x_0,

which the QP backends solve and the exact a priori certificates partition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.models.costs import QuadraticCost
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.polyhedral import Box


@dataclass(frozen=True)
class RowInfo:
    """Where a general constraint row comes from."""

    stage: int  # predicted state index j (x_j), 0 for input rows
    label: str  # "X1", "X2", "U"
    row: int  # row within that constraint


@dataclass(frozen=True)
class CondensedQP:
    """Dense QP data; see the module docstring for the meaning of each array."""

    H: np.ndarray
    F: np.ndarray
    Y: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    w: np.ndarray
    S: np.ndarray
    Phi: np.ndarray  # (N+1, nx, nx)
    Gamma: np.ndarray  # (N+1, nx, N*nu)
    rows: tuple[RowInfo, ...]

    @property
    def n_var(self) -> int:
        return int(self.H.shape[0])

    def linear_term(self, x0: np.ndarray) -> np.ndarray:
        return self.F @ x0

    def rhs(self, x0: np.ndarray) -> np.ndarray:
        return self.w + self.S @ x0

    def value(self, U: np.ndarray, x0: np.ndarray) -> float:
        return float(0.5 * U @ self.H @ U + x0 @ self.F.T @ U + x0 @ self.Y @ x0)

    def trajectory(self, x0: np.ndarray, U: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[
        np.ndarray, np.ndarray
    ]:
        """States ``(N+1, nx)`` and stage costs ``(N,)`` of ``U`` from ``x0`` (vectorised)."""
        states = self.Phi @ x0 + self.Gamma @ U
        inputs = U.reshape(self.Phi.shape[0] - 1, -1)
        xs = states[:-1]
        stage = np.einsum("ni,ij,nj->n", xs, Q, xs) + np.einsum("ni,ij,nj->n", inputs, R, inputs)
        return states, stage

    def describe_row(self, i: int) -> str:
        info = self.rows[i]
        if info.label == "U":
            return f"input constraint row {info.row}"
        return f"constraint {info.label} row {info.row} on predicted state x_{info.stage}"


def condense(problem: OptimalControlProblem) -> CondensedQP:
    """Condense a linear-quadratic :class:`OptimalControlProblem`."""
    dyn = problem.dynamics
    cost = problem.cost
    if not (isinstance(dyn, LinearDynamics) and isinstance(cost, QuadraticCost)):
        raise TypeError("condense() needs linear dynamics and a quadratic cost")
    A, B, Q, R = dyn.A, dyn.B, cost.Q, cost.R
    N, nx, nu = problem.N, problem.nx, problem.nu
    Phi = np.zeros((N + 1, nx, nx))
    Gamma = np.zeros((N + 1, nx, N * nu))
    Phi[0] = np.eye(nx)
    for j in range(1, N + 1):
        Phi[j] = A @ Phi[j - 1]
        Gamma[j] = A @ Gamma[j - 1]
        Gamma[j][:, (j - 1) * nu : j * nu] = B
    H = np.zeros((N * nu, N * nu))
    F = np.zeros((N * nu, nx))
    Y = np.zeros((nx, nx))
    for j in range(N):
        H += Gamma[j].T @ Q @ Gamma[j]
        F += Gamma[j].T @ Q @ Phi[j]
        Y += Phi[j].T @ Q @ Phi[j]
    H += np.kron(np.eye(N), R)
    H = 2.0 * 0.5 * (H + H.T)
    F = 2.0 * F

    rows_G, rows_w, rows_S, info = [], [], [], []
    inputs = problem.inputs
    if isinstance(inputs, Box):
        lb = np.tile(inputs.lower, N)
        ub = np.tile(inputs.upper, N)
    else:
        lb = np.full(N * nu, -np.inf)
        ub = np.full(N * nu, np.inf)
        for j in range(N):
            block = np.zeros((inputs.H.shape[0], N * nu))
            block[:, j * nu : (j + 1) * nu] = inputs.H
            rows_G.append(block)
            rows_w.append(inputs.h)
            rows_S.append(np.zeros((inputs.H.shape[0], nx)))
            info += [RowInfo(j, "U", r) for r in range(inputs.H.shape[0])]
    labels = []
    for seg in problem.schedule.segments:
        labels += [seg.label] * seg.length
    for j, constraint in enumerate(problem.schedule.constraints(), start=1):
        if constraint is None:
            continue
        aff = constraint.affine_rows()
        rows_G.append(aff.E_prev @ Gamma[j - 1] + aff.E @ Gamma[j])
        rows_w.append(aff.e)
        rows_S.append(-(aff.E_prev @ Phi[j - 1] + aff.E @ Phi[j]))
        info += [RowInfo(j, labels[j - 1], r) for r in range(aff.count)]
    if rows_G:
        G, w, S = np.vstack(rows_G), np.concatenate(rows_w), np.vstack(rows_S)
    else:
        G, w, S = np.zeros((0, N * nu)), np.zeros(0), np.zeros((0, nx))
    for name, arr in (("H", H), ("F", F), ("G", G), ("S", S)):
        if not np.all(np.isfinite(arr)):
            from hcmpc.exceptions import ConfigError

            raise ConfigError(
                "model", f"the condensed QP ({name}) overflows over N = {N} steps; the dynamics "
                "or weights are too large for this horizon")
    return CondensedQP(H, F, Y, lb, ub, G, w, S, Phi, Gamma, tuple(info))


def first_infeasible_stage(qp: CondensedQP, x0: np.ndarray) -> tuple[int, list[str]] | None:
    """Smallest ``j`` such that no input sequence keeps ``x_1 .. x_j`` feasible.

    Used to explain an infeasible QP: returns ``(j, labels of the rows on x_j)``,
    or ``None`` if the rows are jointly feasible (the failure is numerical).
    """
    from scipy.optimize import linprog

    rhs = qp.rhs(x0)
    stages = np.array([r.stage for r in qp.rows], dtype=int)
    bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
              for lo, hi in zip(qp.lb, qp.ub)]

    def feasible(j: int) -> bool:
        keep = stages <= j
        if not np.any(keep):
            return True
        res = linprog(np.zeros(qp.n_var), A_ub=qp.G[keep], b_ub=rhs[keep], bounds=bounds,
                      method="highs")
        return res.status != 2

    last = int(stages.max()) if stages.size else 0
    if feasible(last):
        return None
    lo, hi = 0, last  # feasible(lo) is True (no rows), feasible(hi) is False
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    labels = sorted({qp.rows[i].label for i in np.nonzero(stages == hi)[0]})
    return hi, labels
