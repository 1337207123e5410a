"""Affine laws of the auxiliary QPs on a cell of the partition (global a priori method).

Every problem a certificate reads is a strictly convex parametric QP (the
condensed QP of :mod:`hcmpc.transcription.condensed`, parametric in its initial
state ``theta``). On a critical region with active set ``A`` the KKT system

.. math:: H v + F\\theta + A_{\\mathcal A}^\\top \\mu = 0, \\qquad
          A_{\\mathcal A} v = b_{\\mathcal A} + s_{\\mathcal A}\\theta

makes ``v`` and ``mu`` affine in ``theta`` (Bemporad et al., the paper's a
priori example); the region is where the inactive rows stay feasible and
``mu >= 0``. Composed along the nodes of :mod:`hcmpc.certificates.formulas.ratios`, the
optimisers are affine in ``x_k`` on a cell, and values and stage costs are
quadratic forms in ``z = (x_k, 1)`` (:class:`Form`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hcmpc.problem import OptimalControlProblem
from hcmpc.transcription.condensed import condense

#: activity threshold on multipliers, relative to their scale
ACTIVE_TOL = 1e-9
#: primal/dual feasibility tolerance of the laws at a leaf's vertices, relative
VERTEX_TOL = 1e-7
#: constraint slack allowed to the problems (the tolerance X1's invariance is checked with)
FEASIBILITY_TOL = 1e-8


class PartitionError(Exception):
    """The partition could not be completed (infeasible node, degeneracy or budget)."""

    def __init__(self, message: str, state: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.state = state


class BudgetExhausted(PartitionError):
    """The partition's piece or time budget ran out: the cover is incomplete, nothing failed."""


@dataclass(frozen=True, eq=False)
class QPData:
    """One condensed QP with every inequality as a row ``A v <= b + s theta``."""

    name: str
    H: np.ndarray
    F: np.ndarray
    Y: np.ndarray
    A: np.ndarray
    b: np.ndarray
    s: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Psi: np.ndarray
    Theta: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    laws: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, problem: OptimalControlProblem) -> QPData:
        qp = condense(problem)
        n, nx = qp.n_var, problem.nx
        N, nu = problem.N, problem.nu
        eye = np.eye(n)
        keep_u, keep_l = np.isfinite(qp.ub), np.isfinite(qp.lb)
        A = np.vstack([eye[keep_u], -eye[keep_l], qp.G])
        b = np.concatenate([qp.ub[keep_u], -qp.lb[keep_l], qp.w])
        s = np.vstack([np.zeros((int(keep_u.sum() + keep_l.sum()), nx)), qp.S])
        Psi = getattr(qp, "Psi", None)
        Theta = getattr(qp, "Theta", None)
        if Psi is None or Theta is None:  # plain condensing: v is the input sequence
            Psi = np.zeros((N, nu, nx))
            Theta = np.zeros((N, nu, n))
            for j in range(N):
                Theta[j][:, j * nu:(j + 1) * nu] = np.eye(nu)
        cost = problem.cost
        return cls(problem.name, qp.H, qp.F, qp.Y, A, b, s, qp.Phi, qp.Gamma, np.asarray(Psi),
                   np.asarray(Theta), cost.Q, cost.R)  # type: ignore[attr-defined]

    def active_set(self, theta: np.ndarray) -> tuple[tuple[int, ...], bool]:
        """Active rows of the optimum at ``theta`` (DAQP, multipliers above the threshold).

        The flag says whether the constraints had to be relaxed by
        :data:`FEASIBILITY_TOL` to be feasible at ``theta``: ``X1`` is control
        invariant only up to its check's tolerance, so a state on its boundary
        may need that slack.
        """
        import daqp

        rhs = self.b + self.s @ theta
        lower = np.full(rhs.size, -1e30)
        _, _, flag, info = daqp.solve(self.H, self.F @ theta, self.A, rhs, lower,
                                      primal_tol=1e-12, dual_tol=1e-12)
        relaxed = flag == -1
        if relaxed:
            _, _, flag, info = daqp.solve(self.H, self.F @ theta, self.A,
                                          rhs + FEASIBILITY_TOL * (1.0 + np.abs(rhs)), lower,
                                          primal_tol=1e-12, dual_tol=1e-12)
        if flag != 1:
            raise PartitionError(f"{self.name} has no optimum at {np.round(theta, 9).tolist()} "
                                 f"(DAQP exitflag {flag})", theta)
        lam = np.asarray(info["lam"], dtype=float)
        scale = max(1.0, float(np.max(np.abs(lam)))) if lam.size else 1.0
        return tuple(int(i) for i in np.nonzero(lam > ACTIVE_TOL * scale)[0]), relaxed

    def law(self, active: tuple[int, ...]) -> Law:
        """KKT law of ``active`` (cached); dependent active rows are kept as inactive rows."""
        found = self.laws.get(active)
        if found is None:
            found = self.laws[active] = _kkt_law(self, active)
        return found


@dataclass(frozen=True)
class Law:
    """``v = Lv theta + lv`` and ``mu = Lm theta + lm`` on the rows ``kept``."""

    Lv: np.ndarray
    lv: np.ndarray
    Lm: np.ndarray
    lm: np.ndarray
    kept: np.ndarray
    inactive: np.ndarray


def _kkt_law(qp: QPData, active: tuple[int, ...]) -> Law:
    n, nx = qp.H.shape[0], qp.F.shape[1]
    kept: list[int] = []
    for r in active:  # a linearly independent subset (LICQ may fail at degenerate vertices)
        if np.linalg.matrix_rank(qp.A[kept + [r]], tol=1e-10) == len(kept) + 1:
            kept.append(r)
    m = len(kept)
    GA = qp.A[kept]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = qp.H
    K[:n, n:] = GA.T
    K[n:, :n] = GA
    rhs_theta = np.vstack([-qp.F, qp.s[kept]])
    rhs_const = np.concatenate([np.zeros(n), qp.b[kept]])
    sol = np.linalg.solve(K, np.column_stack([rhs_theta, rhs_const]))
    inactive = np.setdiff1d(np.arange(qp.A.shape[0]), np.array(kept, dtype=int))
    return Law(sol[:n, :nx], sol[:n, nx], sol[n:, :nx], sol[n:, nx], np.array(kept, dtype=int),
               inactive)


def _hom(M: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Affine map ``M x + c`` as a matrix on ``z = (x, 1)``."""
    return np.column_stack([M, c])


@dataclass(frozen=True)
class NodeLaw:
    """A node's optimiser on a cell, as affine maps of ``z = (x_k, 1)``."""

    theta: np.ndarray  # (nx, nx+1)
    v: np.ndarray  # (n_var, nx+1)
    states: np.ndarray  # (N+1, nx, nx+1)
    inputs: np.ndarray  # (N, nu, nx+1)
    qp: QPData
    law: Law
    relaxed: bool = False  # identified with the constraints relaxed by FEASIBILITY_TOL

    def value_form(self) -> np.ndarray:
        qp, V, T = self.qp, self.v, self.theta
        P = 0.5 * V.T @ qp.H @ V + T.T @ qp.F.T @ V + T.T @ qp.Y @ T
        return 0.5 * (P + P.T)

    def stage_form(self, n: int) -> np.ndarray:
        X, U = self.states[n], self.inputs[n]
        P = X.T @ self.qp.Q @ X + U.T @ self.qp.R @ U
        return 0.5 * (P + P.T)


def node_law(qp: QPData, law: Law, theta: np.ndarray, relaxed: bool = False) -> NodeLaw:
    V = law.Lv @ theta
    V[:, -1] += law.lv
    states = np.einsum("jab,bc->jac", qp.Phi, theta) + np.einsum("jab,bc->jac", qp.Gamma, V)
    inputs = np.einsum("jab,bc->jac", qp.Psi, theta) + np.einsum("jab,bc->jac", qp.Theta, V)
    return NodeLaw(theta, V, states, inputs, qp, law, relaxed)


def validity_rows(nl: NodeLaw, magnitudes: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Rows ``c`` with ``c . z <= 0`` on the region where the node's law is its optimiser.

    With ``magnitudes`` also the size of the terms each row was computed from,
    so that a row equal to zero up to round-off can be recognised as such (a
    weakly active constraint whose slack vanishes on the whole region).
    """
    qp, law = nl.qp, nl.law
    I = law.inactive
    e = np.zeros(nl.theta.shape[1])
    e[-1] = 1.0
    primal = qp.A[I] @ nl.v - qp.s[I] @ nl.theta - np.outer(qp.b[I], e)
    dual = -(law.Lm @ nl.theta + np.outer(law.lm, e))
    rows = np.vstack([primal, dual])
    if not magnitudes:
        return rows
    T, V = np.abs(nl.theta), np.abs(nl.v)
    size_p = np.abs(qp.A[I]) @ V + np.abs(qp.s[I]) @ T + np.outer(np.abs(qp.b[I]), e)
    size_d = np.abs(law.Lm) @ T + np.outer(np.abs(law.lm), e)
    return rows, np.max(np.vstack([size_p, size_d]), axis=1)


class Form:
    """A quadratic form ``z' P z`` in ``z = (x, 1)`` (what ratios compute on a cell).

    ``scale`` bounds the magnitude of the terms it was computed from
    (elementwise), so that a difference of two equal values is recognised as
    zero within round-off.
    """

    __slots__ = ("P", "scale")

    def __init__(self, P: np.ndarray, scale: np.ndarray | None = None) -> None:
        self.P = P
        self.scale = np.abs(P) if scale is None else scale

    def __add__(self, other: Form) -> Form:
        return Form(self.P + other.P, self.scale + other.scale)

    def __sub__(self, other: Form) -> Form:
        return Form(self.P - other.P, self.scale + other.scale)

    def __neg__(self) -> Form:
        return Form(-self.P, self.scale)

    def __mul__(self, scalar: float) -> Form:
        return Form(float(scalar) * self.P, abs(float(scalar)) * self.scale)

    __rmul__ = __mul__


@dataclass
class CellEvaluation:
    """The ratios' evaluation protocol on one leaf: values and stage costs as :class:`Form`."""

    N: int
    Ntilde: int
    laws: dict[str, NodeLaw]

    def value(self, node: str) -> Form:
        return Form(self.laws[node].value_form())

    def stage_cost(self, node: str, n: int) -> Form:
        return Form(self.laws[node].stage_form(n))
