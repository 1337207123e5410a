"""The linear comparison example of Section VI-B (planar double integrator).

State ``[px, py, vx, vy]``, input ``[ax, ay]`` in ``[-2, 2]^2``. The velocity
bound ``|vx| + |vy| <= 2`` holds on every predicted state (``X2``); the two
discrete-time CBF constraints

    h1(x) = 5/9 px + py + 0.5/9,    h2(x) = px - py + 1.6,
    h(x_{j+1}) >= (1 - gamma) h(x_j),  gamma = 0.8,

hold on the first ``N - Ntilde + 1`` predicted states (``X1``).

The paper does not give the sample time or the weights; hcmpc uses
``dt = 0.2`` (zero-order-hold double integrator), ``Q = 10 I``, ``R = I``.

:func:`speed_limit_variant` is hcmpc's own variant (not in the paper) in which
the near-term set binds in the tail, so that ``delta > 0`` in Theorem 1.
"""

from __future__ import annotations

import numpy as np

from hcmpc.models import LinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box, CBFConstraint, Intersection, Polytope

DT = 0.2
GAMMA = 0.8
Q_WEIGHT = 10.0
R_WEIGHT = 1.0
U_BOUND = 2.0
V_BOUND = 2.0
X0 = np.array([-0.8, 0.6, -0.45, 0.65])
#: h(x) = a x + b, one row per barrier
CBF_A = np.array([[5.0 / 9.0, 1.0, 0.0, 0.0], [1.0, -1.0, 0.0, 0.0]])
CBF_B = np.array([0.5 / 9.0, 1.6])


def matrices(dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold double integrator in two axes."""
    eye = np.eye(2)
    A = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    B = np.vstack([0.5 * dt**2 * eye, dt * eye])
    return A, B


def velocity_set() -> Polytope:
    """``|vx| + |vy| <= 2`` as four rows."""
    H = np.array([[0, 0, 1, 1], [0, 0, 1, -1], [0, 0, -1, 1], [0, 0, -1, -1]], dtype=float)
    return Polytope(H, np.full(4, V_BOUND), name="sets.velocity")


def problem(N: int = 20, Ntilde: int = 10, dt: float = DT, q: float = Q_WEIGHT,
            r: float = R_WEIGHT) -> HCMPCProblem:
    """HC-MPC family of the double-integrator comparison."""
    A, B = matrices(dt)
    velocity = velocity_set()
    cbf = CBFConstraint(gamma=GAMMA, a=CBF_A, b=CBF_B, name="sets.cbf")
    return HCMPCProblem(
        dynamics=LinearDynamics(A, B),
        cost=QuadraticCost(q * np.eye(4), r * np.eye(2)),
        inputs=Box(np.full(2, -U_BOUND), np.full(2, U_BOUND), name="inputs"),
        X1=Intersection((velocity, cbf), name="sets.X1"),
        X2=velocity,
        N=N,
        Ntilde=Ntilde,
    )


#: speed limit of :func:`speed_limit_variant`
VX_LIMIT = 0.3


def speed_limit_variant(N: int = 20, Ntilde: int = 10, vx_max: float = VX_LIMIT) -> HCMPCProblem:
    """Variant (hcmpc's, not the paper's) in which the near-term set binds in the tail.

    ``X1`` adds ``vx <= vx_max`` to the velocity bound and the CBF constraints. The
    closed loop from :data:`X0` accelerates to ``vx`` of about 0.51, so the
    unconstrained continuation ``x_d^*(1|x_s)`` leaves ``X1`` at switching states of
    the accelerating phase: ``V_Ntilde^Ntilde(x_s) > V_Ntilde(x_s)`` there and ``delta``
    of eq:VtildeVdiff1 is positive for large ``Ntilde``. (A half-plane ``px + py >= w``
    cannot do this: ``px + py`` increases along every predicted path from ``X0``, so
    such a wall binds at ``x(1|x_0)`` only.)
    """
    A, B = matrices(DT)
    velocity = velocity_set()
    cbf = CBFConstraint(gamma=GAMMA, a=CBF_A, b=CBF_B, name="sets.cbf")
    limit = Polytope(np.array([[0.0, 0.0, 1.0, 0.0]]), np.array([vx_max]), name="sets.speed_limit")
    return HCMPCProblem(
        dynamics=LinearDynamics(A, B),
        cost=QuadraticCost(Q_WEIGHT * np.eye(4), R_WEIGHT * np.eye(2)),
        inputs=Box(np.full(2, -U_BOUND), np.full(2, U_BOUND), name="inputs"),
        X1=Intersection((velocity, cbf, limit), name="sets.X1"),
        X2=velocity,
        N=N,
        Ntilde=Ntilde,
    )
