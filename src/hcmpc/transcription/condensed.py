"""Condensed QP of a linear-quadratic problem, parametric in the initial state.

With the decision vector ``v`` and the prediction maps

.. math::

    x_j = \\Phi_j x_0 + \\Gamma_j v, \\qquad u_j = \\Psi_j x_0 + \\Theta_j v,

the problem eq:VN_Ntilde (or eq:VN) becomes the multiparametric QP

.. math::

    V(x_0) = \\min_v \\tfrac12 v^\\top H v + x_0^\\top F^\\top v + x_0^\\top Y x_0
    \\quad \\text{s.t.}\\quad lb \\le v \\le ub,\\; G v \\le w + S x_0,

which the QP backends solve and the exact a priori certificates partition.

Plain condensing takes ``v = (u_0, .., u_{N-1})`` (``Psi = 0``, ``Theta`` a
selection), so ``Phi_j = A^j``: for an unstable ``A`` the entries of ``H``
grow like ``rho(A)^{2N}`` and the QP is numerically useless at long horizons.
*Pre-stabilised* condensing writes ``u_j = K x_j + v_j`` with ``K`` the
unconstrained LQR gain (``scipy.linalg.solve_discrete_are``), so that
``Phi_j = (A + B K)^j`` decays; the input set becomes general rows and the QP
stays well conditioned at any ``N``. :func:`condense` picks by an upper bound
of the condition number of the plain Hessian (:func:`plain_condition_bound`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.models.costs import QuadraticCost
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.polyhedral import Box
from hcmpc.transcription.stage_lp import StageLP

log = logging.getLogger(__name__)

#: plain condensing is used while :func:`plain_condition_bound` stays below this value
#: (relative round-off of a QP solution is about ``cond(H) * 1e-16``)
PRESTABILISE_ABOVE = 1e6


class RowInfo(NamedTuple):
    """Where a general constraint row comes from.

    Attributes
    ----------
    stage : int
        Predicted-state index ``j`` of a state row (``x_j``), input index ``j``
        of an input row (``u_j``).
    label : str
        ``"X1"``, ``"X2"`` (the schedule's segment label) or ``"U"``.
    row : int
        Row within that constraint.
    """

    stage: int
    label: str
    row: int


@dataclass(frozen=True)
class CondensedQP:
    """Dense QP data; see the module docstring for the meaning of each array.

    Attributes
    ----------
    H : ndarray, shape (n_var, n_var)
        Positive definite Hessian.
    F : ndarray, shape (n_var, nx)
    Y : ndarray, shape (nx, nx)
    lb, ub : ndarray, shape (n_var,)
        Simple bounds on ``v`` (``±inf`` where absent; all infinite when pre-stabilised).
    G : ndarray, shape (m, n_var)
    w : ndarray, shape (m,)
    S : ndarray, shape (m, nx)
    Phi, Gamma : ndarray, shapes (N+1, nx, nx) and (N+1, nx, n_var)
        State maps ``x_j = Phi[j] x0 + Gamma[j] v``.
    Psi, Theta : ndarray, shapes (N, nu, nx) and (N, nu, n_var)
        Input maps ``u_j = Psi[j] x0 + Theta[j] v``.
    gain : ndarray of shape (nu, nx) or None
        The pre-stabilising ``K`` (``u_j = K x_j + v_j``), ``None`` for plain condensing.
    rows : tuple of RowInfo
        Origin of each row of ``G``.
    source : OptimalControlProblem or None
        The condensed problem (its stage-wise rows give sparse feasibility LPs).
    """

    H: np.ndarray
    F: np.ndarray
    Y: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    w: np.ndarray
    S: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Psi: np.ndarray
    Theta: np.ndarray
    gain: np.ndarray | None
    rows: tuple[RowInfo, ...]
    source: OptimalControlProblem | None = field(default=None, repr=False, compare=False)

    @cached_property
    def stage_lp(self) -> StageLP | None:
        """Sparse stage-wise feasibility LPs of :attr:`source` (``None`` without a source)."""
        return StageLP(self.source) if self.source is not None else None

    @property
    def n_var(self) -> int:
        return int(self.H.shape[0])

    @property
    def N(self) -> int:
        return int(self.Psi.shape[0])

    @property
    def prestabilised(self) -> bool:
        return self.gain is not None

    def linear_term(self, x0: np.ndarray) -> np.ndarray:
        """``F x0``."""
        return self.F @ x0

    def rhs(self, x0: np.ndarray) -> np.ndarray:
        """``w + S x0``."""
        return self.w + self.S @ x0

    def value(self, v: np.ndarray, x0: np.ndarray) -> float:
        """The QP objective ``0.5 v'Hv + x0'F'v + x0'Y x0`` (the OCP's cost of ``v``)."""
        return float(0.5 * v @ self.H @ v + x0 @ self.F.T @ v + x0 @ self.Y @ x0)

    def inputs(self, x0: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Predicted inputs ``(N, nu)``: ``u_j = Psi[j] x0 + Theta[j] v``."""
        return self.Psi @ x0 + self.Theta @ v

    def states(self, x0: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Predicted states ``(N+1, nx)``: ``x_j = Phi[j] x0 + Gamma[j] v``."""
        return self.Phi @ x0 + self.Gamma @ v

    def trajectory(self, x0: np.ndarray, v: np.ndarray, Q: np.ndarray,
                   R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N+1, nx)`` and stage costs ``(N,)`` of ``v`` from ``x0`` (eq:VN_Ntilde)."""
        states = self.states(x0, v)
        inputs = self.inputs(x0, v)
        xs = states[:-1]
        stage = np.einsum("ni,ij,nj->n", xs, Q, xs) + np.einsum("ni,ij,nj->n", inputs, R, inputs)
        return states, stage

    def describe_row(self, i: int) -> str:
        """Human-readable origin of row ``i`` of ``G``."""
        info = self.rows[i]
        if info.label == "U":
            return f"input constraint row {info.row} on u_{info.stage}"
        return f"constraint {info.label} row {info.row} on predicted state x_{info.stage}"


def _key(*arrays: np.ndarray) -> tuple:
    return tuple((a.shape, a.tobytes()) for a in arrays)


#: LQR gains and ``||A^i B||_F^2`` sequences by model: the auxiliary problems of one family
#: (every horizon of a certificate) share them
_GAINS: dict[tuple, np.ndarray | None] = {}
_POWERS: dict[tuple, tuple[list[float], np.ndarray]] = {}
_CACHE_SIZE = 64


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """Unconstrained infinite-horizon LQR gain ``K`` (``u = K x``), or ``None``.

    When ``(A, B)`` is not stabilisable the plain DARE has no stabilising
    solution; the discounted problem ``(A / r, B / r)`` with ``r`` just above
    the largest uncontrollable eigenvalue modulus is solved instead, which
    places every controllable mode of ``A + B K`` inside the disc of radius
    ``r`` (the uncontrollable ones cannot move). ``None`` if that fails too.
    The result is cached by ``(A, B, Q, R)`` (read-only array).
    """
    key = _key(A, B, Q, R)
    if key not in _GAINS:
        if len(_GAINS) >= _CACHE_SIZE:
            _GAINS.clear()
        K = _lqr_gain(A, B, Q, R)
        if K is not None:
            K.setflags(write=False)
        _GAINS[key] = K
    return _GAINS[key]


def _lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    import scipy.linalg as sla

    def attempt(r: float) -> np.ndarray | None:
        try:
            P = sla.solve_discrete_are(A / r, B / r, Q, R)
            K = -np.linalg.solve(R + B.T @ P @ B / r**2, B.T @ P @ A / r**2)
        except (np.linalg.LinAlgError, ValueError):
            return None
        return K if np.all(np.isfinite(K)) else None

    K = attempt(1.0)
    if K is not None:
        return K
    nx = A.shape[0]
    radius = 0.0
    for lam in np.linalg.eigvals(A):
        if np.linalg.matrix_rank(np.hstack([A - lam * np.eye(nx), B]), tol=1e-9) < nx:
            radius = max(radius, abs(lam))  # uncontrollable mode (PBH test)
    if radius >= 1.0:
        K = attempt(1.01 * radius)
    if K is None:
        log.info("no pre-stabilising gain for this (A, B); plain condensing is used")
    return K


def plain_condition_bound(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                          N: int) -> float:
    """Upper bound of ``cond(H)`` for plain condensing over ``N`` steps.

    ``H = 2 (sum_j Gamma_j' Q Gamma_j + I (x) R)`` gives
    ``cond(H) <= (lmax(R) + lmax(Q) sum_{i<N} (N-1-i) ||A^i B||_F^2) / lmin(R)``.
    """
    key = _key(A, B)
    if key not in _POWERS:
        if len(_POWERS) >= _CACHE_SIZE:
            _POWERS.clear()
        _POWERS[key] = ([], B.copy())  # the norms so far and the next power A^i B
    norms, M = _POWERS[key]
    with np.errstate(over="ignore", invalid="ignore"):
        while len(norms) < N - 1:
            norms.append(float(np.sum(M * M)))
            M = A @ M
    _POWERS[key] = (norms, M)
    total = sum((N - 1 - i) * norms[i] for i in range(N - 1))
    if not np.isfinite(total):
        return float("inf")
    q = float(np.max(np.linalg.eigvalsh(Q)))
    r_eig = np.linalg.eigvalsh(R)
    return float((r_eig[-1] + q * total) / r_eig[0])


def _prediction_maps(A: np.ndarray, B: np.ndarray, K: np.ndarray | None,
                     N: int) -> tuple[np.ndarray, ...]:
    nx, nu = B.shape
    n = N * nu
    Acl = A if K is None else A + B @ K
    Phi = np.zeros((N + 1, nx, nx))
    Phi[0] = np.eye(nx)
    for j in range(1, N + 1):
        Phi[j] = Acl @ Phi[j - 1]
    # Gamma_j = [Acl^{j-1} B, .., Acl B, B, 0, ..]: block (j, i) is Acl^{j-1-i} B for i < j
    blocks = np.zeros((N + 1, nx, N, nu))
    jj, ii = np.nonzero(np.tri(N + 1, N, -1, dtype=bool))
    blocks[jj, :, ii, :] = (Phi[:N] @ B)[jj - 1 - ii]
    Gamma = blocks.reshape(N + 1, nx, n)
    select = np.zeros((N, nu, N, nu))
    select[np.arange(N), :, np.arange(N), :] = np.eye(nu)
    Theta = select.reshape(N, nu, n)
    if K is None:
        Psi = np.zeros((N, nu, nx))
    else:
        Psi = K @ Phi[:N]
        Theta += K @ Gamma[:N]
    return Phi, Gamma, Psi, Theta


def condense(problem: OptimalControlProblem, prestabilise: bool | None = None) -> CondensedQP:
    """Condense a linear-quadratic :class:`OptimalControlProblem` (eq:VN_Ntilde / eq:VN).

    Parameters
    ----------
    problem : OptimalControlProblem
        Linear dynamics, quadratic cost, affine constraint schedule.
    prestabilise : bool or None
        ``True``: ``u_j = K x_j + v_j`` with the LQR gain (plain condensing if no
        gain exists); ``False``: ``v = u``; ``None`` (default): pre-stabilise when
        :func:`plain_condition_bound` exceeds :data:`PRESTABILISE_ABOVE`.
    """
    dyn, cost = problem.dynamics, problem.cost
    if not (isinstance(dyn, LinearDynamics) and isinstance(cost, QuadraticCost)):
        raise TypeError("condense() needs linear dynamics and a quadratic cost")
    A, B, Q, R = dyn.A, np.asarray(dyn.B, dtype=float), cost.Q, cost.R
    N, nx, nu = problem.N, problem.nx, problem.nu
    if prestabilise is None:
        prestabilise = plain_condition_bound(A, B, Q, R, N) > PRESTABILISE_ABOVE
    K = lqr_gain(A, B, Q, R) if prestabilise else None
    n = N * nu
    with np.errstate(over="ignore", invalid="ignore"):
        Phi, Gamma, Psi, Theta = _prediction_maps(A, B, K, N)
        QG = Q @ Gamma[:N]
        RT = R @ Theta
        H = 2.0 * (np.tensordot(Gamma[:N], QG, axes=([0, 1], [0, 1]))
                   + np.tensordot(Theta, RT, axes=([0, 1], [0, 1])))
        H = 0.5 * (H + H.T)
        F = 2.0 * (np.tensordot(QG, Phi[:N], axes=([0, 1], [0, 1]))
                   + np.tensordot(RT, Psi, axes=([0, 1], [0, 1])))
        Y = (np.tensordot(Phi[:N], Q @ Phi[:N], axes=([0, 1], [0, 1]))
             + np.tensordot(Psi, R @ Psi, axes=([0, 1], [0, 1])))
        Y = 0.5 * (Y + Y.T)
    rows_G: list[np.ndarray] = []
    rows_w: list[np.ndarray] = []
    rows_S: list[np.ndarray] = []
    info: list[RowInfo] = []
    inputs = problem.inputs
    if isinstance(inputs, Box) and K is None:
        lb, ub = np.tile(inputs.lower, N), np.tile(inputs.upper, N)
    else:
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        poly = inputs.as_polytope() if isinstance(inputs, Box) else inputs
        keep = np.isfinite(poly.h)
        Hu, hu = poly.H[keep], poly.h[keep]
        # Hu (Psi_j x0 + Theta_j v) <= hu for every j
        rows_G.append((Hu @ Theta).reshape(-1, n))
        rows_w.append(np.tile(hu, N))
        rows_S.append(-(Hu @ Psi).reshape(-1, nx))
        info += [RowInfo(j, "U", r) for j in range(N) for r in range(hu.size)]
    start = 1
    with np.errstate(over="ignore", invalid="ignore"):
        for seg in problem.schedule.segments:  # x_a .. x_b
            a, b = start, start + seg.length - 1
            start += seg.length
            if seg.constraint is None:
                continue
            aff = seg.constraint.affine_rows()
            rows_G.append((aff.E_prev @ Gamma[a - 1 : b] + aff.E @ Gamma[a : b + 1]).reshape(-1, n))
            rows_w.append(np.tile(aff.e, seg.length))
            rows_S.append(-(aff.E_prev @ Phi[a - 1 : b] + aff.E @ Phi[a : b + 1]).reshape(-1, nx))
            info += [RowInfo(j, seg.label or "X", r) for j in range(a, b + 1)
                     for r in range(aff.count)]
    if rows_G:
        G, w, S = np.vstack(rows_G), np.concatenate(rows_w), np.vstack(rows_S)
    else:
        G, w, S = np.zeros((0, n)), np.zeros(0), np.zeros((0, nx))
    for name, arr in (("H", H), ("F", F), ("Y", Y), ("G", G), ("S", S), ("Gamma", Gamma)):
        if not np.all(np.isfinite(arr)):
            raise ConfigError(
                "model", f"the condensed QP ({name}) overflows over N = {N} steps; the dynamics "
                "or weights are too large for this horizon")
    return CondensedQP(H=H, F=F, Y=Y, lb=lb, ub=ub, G=G, w=w, S=S, Phi=Phi, Gamma=Gamma,
                       Psi=Psi, Theta=Theta, gain=K, rows=tuple(info), source=problem)


def first_infeasible_stage(qp: CondensedQP, x0: np.ndarray) -> tuple[int, list[str]] | None:
    """Smallest ``j`` such that no admissible input sequence keeps ``x_1 .. x_j`` feasible.

    Used to confirm and explain an infeasible QP: returns ``(j, labels of the
    rows on x_j)``, or ``None`` if the rows are jointly feasible (an LP says
    so: a reported infeasibility is then numerical).
    """
    if qp.stage_lp is not None:
        return qp.stage_lp.first_infeasible_stage(x0)
    from scipy.optimize import linprog

    rhs = qp.rhs(x0)
    is_state = np.array([r.label != "U" for r in qp.rows], dtype=bool)
    stages = np.array([r.stage for r in qp.rows], dtype=int)
    bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
              for lo, hi in zip(qp.lb, qp.ub)]

    def feasible(j: int) -> bool:
        # input rows of u_0..u_{j-1} and state rows of x_1..x_j
        keep = np.where(is_state, stages <= j, stages < j)
        if not np.any(keep):
            return True
        res = linprog(np.zeros(qp.n_var), A_ub=qp.G[keep], b_ub=rhs[keep], bounds=bounds,
                      method="highs")
        return res.status != 2

    last = int(stages[is_state].max()) if np.any(is_state) else 0
    if feasible(max(last, qp.N)):
        return None
    lo, hi = 0, max(last, qp.N)  # feasible(lo) is True (no state rows), feasible(hi) False
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    labels = sorted({qp.rows[i].label for i in np.nonzero(is_state & (stages == hi))[0]})
    return hi, labels or ["U"]
