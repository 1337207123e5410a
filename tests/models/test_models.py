import numpy as np
import pytest

from hcmpc import ConfigError, ContinuousDynamics, LinearDynamics, NonlinearDynamics, QuadraticCost
from hcmpc.models import GeneralCost


def test_linear_step():
    dyn = LinearDynamics([[1.5]], [[1.0]])
    assert dyn.step([2.0], [-1.0]) == pytest.approx([2.0])
    assert dyn.casadi_function()([2.0], [-1.0]).full().ravel() == pytest.approx([2.0])


@pytest.mark.parametrize(
    "A, B, match",
    [
        ([[1.0, 0.0]], [[1.0]], "square"),
        ([[1.0]], [[1.0], [2.0]], "expected 1 rows"),
        ([[np.inf]], [[1.0]], "finite"),
    ],
)
def test_linear_validation(A, B, match):
    with pytest.raises(ConfigError, match=match):
        LinearDynamics(A, B)


def test_rk4_matches_exact_linear_flow():
    # dx/dt = -x: RK4 with 4 sub-steps over 0.4 s is accurate to ~1e-7
    dyn = ContinuousDynamics(lambda x, u: -x + u, 1, 1, dt=0.4, substeps=4)
    assert dyn.step([1.0], [0.0])[0] == pytest.approx(np.exp(-0.4), rel=1e-6)


def test_nonlinear_output_size_checked():
    with pytest.raises(ConfigError, match="must return 2 values"):
        NonlinearDynamics(lambda x, u: x[0] + u, 2, 1)


@pytest.mark.parametrize(
    "Q, R, match",
    [
        ([[1.0, 0.0], [0.0, 0.0]], [[1.0]], "^Q: must be positive definite"),
        ([[1.0]], [[-1.0]], "^R: must be positive definite"),
        ([[1.0, 2.0], [0.0, 1.0]], [[1.0]], "symmetric"),
    ],
)
def test_quadratic_cost_validation(Q, R, match):
    with pytest.raises(ConfigError, match=match):
        QuadraticCost(Q, R)


def test_general_cost_must_vanish_at_origin():
    with pytest.raises(ConfigError, match="vanish at the origin"):
        GeneralCost(lambda x, u: x[0] ** 2 + 1.0, 1, 1)
    cost = GeneralCost(lambda x, u: x[0] ** 4 + u[0] ** 2, 1, 1)
    assert cost([2.0], [1.0]) == pytest.approx(17.0)
