import casadi as ca
import numpy as np
import pytest

from hcmpc import Box, CBFConstraint, ConfigError, Intersection, KeepOutBall, NormBound, Polytope
from hcmpc.sets import NonlinearConstraint, hc_schedule, polytope_contains, uc_schedule


def test_box_rows_and_membership():
    box = Box([-1.0, -np.inf], [2.0, 3.0])
    rows = box.affine_rows()
    assert rows.count == 3  # the infinite bound is dropped
    assert box.contains([0.0, -100.0])
    assert not box.contains([2.5, 0.0])
    assert box.violation([2.5, 0.0]) == pytest.approx(0.5)


@pytest.mark.parametrize(
    "lower, upper, match",
    [
        ([1.0], [0.0], "lower\\[0\\] = 1.0 > upper\\[0\\] = 0.0"),
        ([0.0, 1.0], [1.0], "lower has 2 entries but upper has 1"),
        ([float("nan")], [1.0], "NaN"),
        ([], [], "empty"),
        (["a"], [1.0], "numbers"),
    ],
)
def test_box_validation(lower, upper, match):
    with pytest.raises(ConfigError, match=match):
        Box(lower, upper, name="sets.X1")


def test_polytope_inclusion_lp():
    inner = Box([-1.0, -1.0], [1.0, 1.0])
    outer = Polytope(np.array([[1.0, 1.0], [-1.0, -1.0]]), np.array([2.0, 2.0]))
    assert polytope_contains(inner, outer)[0]
    tight = Polytope(np.array([[1.0, 1.0]]), np.array([1.5]))
    ok, why = polytope_contains(inner, tight)
    assert not ok and "reaches 2" in why


def test_cbf_rows_link_previous_state():
    cbf = CBFConstraint(gamma=0.8, a=[[1.0, 0.0]], b=[0.5])
    assert cbf.links_previous
    # h(x_prev) = 1.5, h(x) = 0.2 < (1 - 0.8) * 1.5 = 0.3 -> violated by 0.1
    assert cbf.violation(np.array([-0.3, 0.0]), np.array([1.0, 0.0])) == pytest.approx(0.1)
    assert cbf.violation(np.array([-0.1, 0.0]), np.array([1.0, 0.0])) == 0.0


def test_nonlinear_cbf_matches_affine():
    affine = CBFConstraint(gamma=0.5, a=[[2.0, -1.0]], b=[0.3])
    nonlinear = CBFConstraint(gamma=0.5, h=lambda x: 2.0 * x[0] - x[1] + 0.3, dim=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, xp = rng.normal(size=2), rng.normal(size=2)
        assert nonlinear.residual(x, xp) == pytest.approx(affine.residual(x, xp))


def test_keep_out_ball_and_norm_bound():
    ball = KeepOutBall(np.eye(2), [0.0, 0.0], radius=1.0, margin=0.1)
    assert ball.violation([0.5, 0.0]) == pytest.approx(1.1 - 0.25)
    assert ball.contains([2.0, 0.0])
    speed = NormBound(np.eye(2), 2.0)
    assert speed.contains([1.0, 1.0]) and not speed.contains([2.0, 1.0])


def test_intersection_and_general_constraint():
    g = NonlinearConstraint(lambda x: ca.vertcat(x[0] ** 2 - 1.0), dim=2)
    both = Intersection((Box([-5, -5], [5, 5]), g))
    assert not both.is_affine
    assert both.contains([0.5, 4.0]) and not both.contains([1.5, 0.0])
    with pytest.raises(ConfigError, match="same dimension"):
        Intersection((Box([0], [1]), Box([0, 0], [1, 1])))


def test_schedules():
    X1, X2 = Box([-1], [1]), Box([-2], [2])
    s = hc_schedule(X1, X2, 5, 3)
    assert s.horizon == 5
    assert [c is X1 for c in s.constraints()] == [True, True, True, False, False]
    assert uc_schedule(X2, 4).constraints() == [X2] * 4
    for N, Nt, match in [(1, 2, "N >= 2"), (5, 1, "Ntilde >= 2"), (3, 4, "exceeds N")]:
        with pytest.raises(ConfigError, match=match):
            hc_schedule(X1, X2, N, Nt)
