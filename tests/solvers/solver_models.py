"""Problems shared by the solver tests."""

from __future__ import annotations

import numpy as np

from hcmpc.models import NonlinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box, CBFConstraint, Intersection, NormBound, Polytope


def pendulum(N: int = 8, Ntilde: int = 4) -> HCMPCProblem:
    """Nonlinear pendulum: polytopic inputs, a norm bound and a nonlinear (linking) CBF."""
    dt = 0.1

    def f(x, u):
        import casadi as ca

        return ca.vertcat(x[0] + dt * x[1], x[1] + dt * (ca.sin(x[0]) - 0.1 * x[1] + u[0]))

    X1 = Intersection((
        Box([-3.0, -3.0], [3.0, 3.0]),
        NormBound(np.eye(2), 2.5),
        CBFConstraint(gamma=0.5, h=lambda x: 1.0 - 0.25 * x[0] ** 2, dim=2),
    ))
    return HCMPCProblem(
        dynamics=NonlinearDynamics(f, 2, 1),
        cost=QuadraticCost(np.diag([1.0, 0.1]), np.array([[0.5]])),
        inputs=Polytope(np.array([[1.0], [-1.0]]), np.array([2.0, 1.5])),
        X1=X1, X2=Box([-5.0, -5.0], [5.0, 5.0]), N=N, Ntilde=Ntilde,
    )
