import numpy as np
import pytest

from hcmpc import (
    Box,
    ConfigError,
    ConstraintSchedule,
    HCMPCProblem,
    LinearDynamics,
    OptimalControlProblem,
    Polytope,
    QuadraticCost,
    Segment,
    build_solver,
)
from hcmpc.examples import scalar


def make(**over):
    kw = dict(dynamics=LinearDynamics([[1.5]], [[1.0]]), cost=QuadraticCost([[1.0]], [[16.0]]),
              inputs=Box([-5.0], [5.0]), X1=Box([-5.0], [5.0]), X2=Box([-15.0], [15.0]), N=5,
              Ntilde=3)
    kw.update(over)
    return HCMPCProblem(**kw)


@pytest.mark.parametrize("over, match", [
    (dict(N=1), "^N: HC-MPC needs N >= 2"),
    (dict(Ntilde=1), "^Ntilde: HC-MPC needs Ntilde >= 2"),
    (dict(Ntilde=6), "^Ntilde: Ntilde = 6 exceeds N = 5"),
    (dict(X1=Box([1.0], [5.0])), "^X1: 0 must lie in X1"),
    (dict(X1=Box([-20.0], [5.0])), "^X1: X1 must lie inside X2"),
    (dict(inputs=Box([1.0], [5.0])), "inputs: 0 must lie in U"),
    (dict(inputs=Box([-np.inf], [5.0])), "inputs: U must be compact"),
    (dict(inputs=Box([-1.0, -1.0], [1.0, 1.0])), "inputs: expected bounds for 1 inputs, got 2"),
    (dict(cost=QuadraticCost(np.eye(2), [[1.0]])), "cost: cost is for"),
    (dict(X2=Box([-1.0, -1.0], [1.0, 1.0])), "^X2: constrains 2 states but the model has 1"),
    (dict(N=5.0), "^N: expected an integer"),
])
def test_problem_validation(over, match):
    with pytest.raises(ConfigError, match=match):
        make(**over)


def test_polytope_inclusion_is_checked_with_lp():
    X2 = Polytope(np.array([[1.0], [-1.0]]), np.array([4.0, 4.0]))
    with pytest.raises(ConfigError, match="X1 must lie inside X2"):
        make(X2=X2)


def test_three_segment_schedule_reduces_to_hc():
    p = scalar.problem(6, 3)
    X1, X2 = p.X1, p.X2
    # [X1 x2, X1 x2, X2 x2] is the HC schedule (X1 on 4 states, X2 on 2) split in three
    sched = ConstraintSchedule((Segment(X1, 2, "X1"), Segment(X1, 2, "X1"), Segment(X2, 2, "X2")))
    ocp = OptimalControlProblem(p.dynamics, p.cost, p.inputs, sched)
    value = build_solver(ocp).solve([5.0]).value
    assert value == pytest.approx(build_solver(p.hc()).solve([5.0]).value, rel=1e-12)
    # a genuine three-horizon schedule: tighter middle set raises the cost
    mid = Box([-3.0], [3.0], name="X_mid")
    sched3 = ConstraintSchedule((Segment(X1, 1), Segment(mid, 3), Segment(X2, 2)))
    ocp3 = OptimalControlProblem(p.dynamics, p.cost, p.inputs, sched3)
    assert build_solver(ocp3).solve([5.0]).value > value
    assert ocp3.N == 6 and ocp3.is_linear_quadratic


def test_schedule_closed_loop_with_generic_controller():
    from hcmpc import MPC, simulate

    p = scalar.problem(6, 3)
    mid = Box([-3.0], [3.0], name="X_mid")
    sched = ConstraintSchedule((Segment(p.X1, 1), Segment(mid, 3), Segment(p.X2, 2)))
    run = simulate(MPC(OptimalControlProblem(p.dynamics, p.cost, p.inputs, sched)), [5.0], 100)
    assert run.success and run.constraint_violation_max <= 1e-9 and not run.truncated
