"""The a priori example of Section VI-A.

``x+ = 1.5 x + u``, ``l = x^2 + 16 u^2``, ``X1 = [-5, 5]``, ``X2 = [-15, 15]``,
``U = [-5, 5]``. ``X1`` is control invariant (``u = -x/2`` holds any state).
"""

from __future__ import annotations

import numpy as np

from hcmpc.models import LinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box

A = 1.5
B = 1.0
Q = 1.0
R = 16.0
X1_BOUND = 5.0
X2_BOUND = 15.0
U_BOUND = 5.0
#: initial states at which the issue's closed-loop checks are run
X0_SET = (5.0, -4.4, 3.0, 1.0, 0.1)
X0 = np.array([5.0])


def problem(N: int = 5, Ntilde: int = 3) -> HCMPCProblem:
    """HC-MPC family of the scalar example with horizons ``(N, Ntilde)``."""
    return HCMPCProblem(
        dynamics=LinearDynamics(np.array([[A]]), np.array([[B]])),
        cost=QuadraticCost(np.array([[Q]]), np.array([[R]])),
        inputs=Box(np.array([-U_BOUND]), np.array([U_BOUND]), name="inputs"),
        X1=Box(np.array([-X1_BOUND]), np.array([X1_BOUND]), name="sets.X1"),
        X2=Box(np.array([-X2_BOUND]), np.array([X2_BOUND]), name="sets.X2"),
        N=N,
        Ntilde=Ntilde,
    )


def holding_input(x: np.ndarray) -> np.ndarray:
    """``u0 = -x/2`` keeps ``f(x, u0) = x`` (one-step holdability, Proposition 4)."""
    return -np.asarray(x, dtype=float) * (A - 1.0) / B
