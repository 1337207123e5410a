"""The nonlinear example of Section VI-B: a 12-state small-angle quadrotor.

Dynamics exactly as printed before eq:state_ctr (NED frame), state
``[x, y, z, phi, theta, psi, u, v, w, p, q, r]``, input
``[ft_bar, tau_x, tau_y, tau_z]`` (thrust above weight and torques), sample
time ``h = 0.4 s``, RK4 with 2 sub-steps. The near-term set is ``X`` of
eq:state_ctr (obstacle at ``[0.4, 1.5, -0.2]``, ``r_obs = 0.5``,
``epsilon = 0.1``, ``z <= 0``, angles within ``pi/9``, rates within
``pi/18``, ``||v|| <= 2``) on the first ``N - Ntilde + 1`` predicted states;
the tail is unconstrained (``X2 = D``).

The paper omits the mass, inertia, weights and input bounds; hcmpc uses
``m = 0.5 kg``, ``g = 9.81``, ``Ix = Iy = 4.856e-3``, ``Iz = 8.801e-3 kg m^2``,
``Q = diag(10, 10, 10, 1, ..., 1)``, ``R = 0.1 I``, ``ft_bar`` in
``[-0.9 m g, m g]`` and torques in ``[-0.1, 0.1]``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hcmpc.models import ContinuousDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box, Intersection, KeepOutBall, NormBound

MASS = 0.5
GRAVITY = 9.81
IX = IY = 4.856e-3
IZ = 8.801e-3
SAMPLE_TIME = 0.4
SUBSTEPS = 2
OBSTACLE = np.array([0.4, 1.5, -0.2])
R_OBS = 0.5
EPS_OBS = 0.1
X0 = np.array([1.0, 2.0, -1.0] + [0.0] * 9)
NX, NU = 12, 4


def ode(x, u):
    """Right-hand side ``f(x, u)`` of the small-angle model."""
    _, _, _, phi, theta, psi, uu, v, w, p, q, r = (x[i] for i in range(NX))
    ft, tx, ty, tz = (u[i] for i in range(NU))
    return ca.vertcat(
        w * (phi * psi + theta) - v * (psi - phi * theta) + uu,
        v * (1 + phi * psi * theta) - w * (phi - psi * theta) + uu * psi,
        w - uu * theta + v * phi,
        p + r * theta + q * phi * theta,
        q - r * phi,
        r + q * phi,
        r * v - q * w - GRAVITY * theta,
        p * w - r * uu + GRAVITY * phi,
        q * uu - p * v - ft / MASS,
        (IY - IZ) / IX * r * q + tx / IX,
        (IZ - IX) / IY * p * r + ty / IY,
        (IX - IY) / IZ * p * q + tz / IZ,
    )


def state_set() -> Intersection:
    """The set ``X`` of eq:state_ctr."""
    position = np.hstack([np.eye(3), np.zeros((3, 9))])
    velocity = np.hstack([np.zeros((3, 6)), np.eye(3), np.zeros((3, 3))])
    inf = np.inf
    ang, rate = np.pi / 9, np.pi / 18
    lower = [-inf, -inf, -inf, -ang, -ang, -ang, -inf, -inf, -inf, -rate, -rate, -rate]
    upper = [inf, inf, 0.0, ang, ang, ang, inf, inf, inf, rate, rate, rate]
    return Intersection(
        (
            KeepOutBall(position, OBSTACLE, R_OBS, EPS_OBS, name="sets.X.obstacle"),
            Box(np.array(lower), np.array(upper), name="sets.X.bounds"),
            NormBound(velocity, 2.0, name="sets.X.speed"),
        ),
        name="sets.X1",
    )


def problem(N: int = 17, Ntilde: int = 2) -> HCMPCProblem:
    """HC-MPC family of the quadrotor example (``N - Ntilde + 1`` states in ``X``)."""
    dynamics = ContinuousDynamics(ode, NX, NU, SAMPLE_TIME, SUBSTEPS)
    Q = np.diag([10.0, 10.0, 10.0] + [1.0] * 9)
    R = 0.1 * np.eye(NU)
    mg = MASS * GRAVITY
    inputs = Box(np.array([-0.9 * mg, -0.1, -0.1, -0.1]), np.array([mg, 0.1, 0.1, 0.1]), name="inputs")
    return HCMPCProblem(dynamics, QuadraticCost(Q, R), inputs, state_set(), None, N, Ntilde)


def fully_constrained(N: int = 17) -> HCMPCProblem:
    """The traditional MPC of Table 1: ``X`` on all ``N`` predicted states.

    Equivalent to ``Ntilde = 1`` in the HC notation; expressed here as the
    HC family with ``X2 = X`` so that every predicted state is constrained.
    """
    base = problem(N, 2)
    return HCMPCProblem(base.dynamics, base.cost, base.inputs, base.X1, base.X1, N, 2)


def obstacle_distance(states: np.ndarray) -> np.ndarray:
    """Distance of each state's position to the obstacle centre."""
    states = np.atleast_2d(states)
    return np.linalg.norm(states[:, :3] - OBSTACLE, axis=1)
