"""Soft sets on every backend that declares ``soft_sets``: exact where the hard problem is
feasible, the least violation where it is not, and a refusal elsewhere.

The mass-spring-damper of ``examples/mass_spring_damper.toml`` (``X1`` control invariant):
from ``x0 = [0.9, -0.5]`` (inside ``X1``) soft and hard controllers give the same closed-loop
inputs to 1e-8; from ``x0 = [1.3, 0.8]`` (outside ``X1``: no input keeps ``x_1`` in ``X1``)
the hard loop stops ``infeasible`` at step 0 while the soft loop goes on to the origin and
reports its slacks.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC, PenaltyCheck, SoftSet, simulate
from hcmpc.backends import backend_names, backends_with, capabilities
from hcmpc.config import parse_config
from hcmpc.exceptions import ConfigError
from hcmpc.solvers import build_solver
from hcmpc.solvers.soft import slacks

ROOT = Path(__file__).resolve().parents[2]
SOFT_BACKENDS = backends_with(soft_sets=True)
NEEDS = {"daqp": "daqp", "osqp": "osqp", "ipopt": "casadi"}
PARAMS = [pytest.param(b, marks=pytest.mark.skipif(
    importlib.util.find_spec(NEEDS.get(b, "casadi")) is None, reason=f"{b} not installed"))
    for b in SOFT_BACKENDS]
FEASIBLE, OUTSIDE = np.array([0.9, -0.5]), np.array([1.3, 0.8])


def msd(soft_X1: bool = True, soft_X2: bool = False):
    data = tomllib.loads((ROOT / "examples" / "mass_spring_damper.toml").read_text())
    problem = parse_config(data).run.problem
    return dataclasses.replace(problem, soft_X1=SoftSet(soft=soft_X1),
                               soft_X2=SoftSet(soft=soft_X2))


def scalar(penalty: float):
    data = tomllib.loads((ROOT / "examples" / "scalar.toml").read_text())
    problem = parse_config(data).run.problem
    return dataclasses.replace(problem, soft_X1=SoftSet(soft=True, penalty=penalty))


def test_the_capabilities_table_names_the_soft_backends() -> None:
    assert {"daqp", "osqp", "ipopt"} <= set(SOFT_BACKENDS)
    assert all(capabilities(b).soft_sets == (b in SOFT_BACKENDS) for b in backend_names())


@pytest.mark.parametrize("backend", PARAMS)
@pytest.mark.parametrize("soft_X2", [False, True])
def test_without_a_disturbance_soft_and_hard_give_the_same_inputs(backend: str,
                                                                   soft_X2: bool) -> None:
    hard, soft = msd(False, False), msd(True, soft_X2)
    run_h = simulate(HCMPC(hard, backend=backend), FEASIBLE, 80)
    run_s = simulate(HCMPC(soft, backend=backend), FEASIBLE, 80, keep_solutions=True)
    assert run_h.success and run_s.success and run_h.steps == run_s.steps
    assert np.max(np.abs(run_s.inputs - run_h.inputs)) <= 1e-8
    assert run_s.slack_max == 0.0 and run_h.slack_max == 0.0
    assert {s.penalty_check for s in run_s.solutions} == {PenaltyCheck.EXACT}
    assert run_s.closed_loop_cost == pytest.approx(run_h.closed_loop_cost, rel=1e-8)


@pytest.mark.parametrize("backend", PARAMS)
def test_outside_X1_the_soft_loop_goes_on_where_the_hard_one_stops(backend: str) -> None:
    run_h = simulate(HCMPC(msd(False), backend=backend), OUTSIDE, 300)
    assert run_h.status == "infeasible" and run_h.failed_step == 0 and run_h.steps == 0
    assert "X1" in run_h.message
    run_s = simulate(HCMPC(msd(True), backend=backend), OUTSIDE, 300, keep_solutions=True)
    assert run_s.success and not run_s.truncated
    first = run_s.solutions[0]
    assert first.penalty_check is PenaltyCheck.RELAXED and first.slack_max > 0.1
    assert "a constraint was relaxed (slack" in first.message
    assert run_s.slack_max == pytest.approx(first.slack_max) and run_s.slacks[0] > 0.1
    assert run_s.slacks[-1] == 0.0  # back inside X1: nothing relaxed
    # the slack is the violation of X1 by the predicted x_1, read off the trajectory
    s, _ = slacks(HCMPC(msd(True)).problem.hc(), OUTSIDE, first.states)
    assert float(np.max(s)) == pytest.approx(first.slack_max)
    assert run_s.constraint_violation[0] == pytest.approx(first.slack_max, rel=1e-6)


def test_the_least_violation_agrees_across_backends() -> None:
    firsts = {}
    for backend in SOFT_BACKENDS:
        if importlib.util.find_spec(NEEDS.get(backend, "casadi")) is None:
            continue
        firsts[backend] = HCMPC(msd(True), backend=backend).solve(OUTSIDE)
    ref = firsts["daqp"]
    for backend, sol in firsts.items():
        assert np.max(np.abs(sol.inputs - ref.inputs)) <= 1e-6, backend
        assert sol.value == pytest.approx(ref.value, rel=1e-7), backend


def test_a_penalty_below_the_dual_norm_is_said(caplog: pytest.LogCaptureFixture) -> None:
    x0 = np.array([5.0])  # the scalar example's x0: X1's bound is active, multiplier ~7.44
    hard = HCMPC(scalar(1e4)).solve(x0)
    assert hard.penalty_check is PenaltyCheck.EXACT and 1.0 < hard.soft_dual_max < 1e4
    enough = HCMPC(scalar(2.0 * hard.soft_dual_max)).solve(x0)
    assert enough.penalty_check is PenaltyCheck.EXACT
    assert np.max(np.abs(enough.inputs - hard.inputs)) <= 1e-8
    with caplog.at_level(logging.WARNING, logger="hcmpc"):
        small = HCMPC(scalar(0.5 * hard.soft_dual_max)).solve(x0)
    assert small.penalty_check is PenaltyCheck.TOO_SMALL and small.slack_max > 0.0
    assert "does not exceed the dual norm" in small.message
    assert any("does not exceed the dual norm" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("backend", sorted(set(backend_names()) - set(SOFT_BACKENDS)))
def test_a_backend_without_soft_sets_refuses_naming_itself_and_the_set(backend: str) -> None:
    with pytest.raises(ConfigError) as err:
        build_solver(msd(True).hc(), backend)
    text = str(err.value)
    assert err.value.field == "solver.backend"
    assert f"backend {backend!r} does not support soft sets" in text and "X1" in text
    with pytest.raises(ConfigError, match="X2"):
        build_solver(msd(False, True).hc(), backend)


@pytest.mark.skipif(importlib.util.find_spec("casadi") is None, reason="casadi not installed")
def test_a_nonlinear_model_with_a_soft_set_goes_on_and_says_what_it_cannot_decide() -> None:
    """The pendulum (nonlinear dynamics, IPOPT) from a state whose x_1 must leave X1."""
    from hcmpc.config import load_config

    config = ROOT / "examples" / "pendulum" / "pendulum.toml"
    hard = load_config(config).run.problem
    x0 = np.array([0.8, 1.0])
    stopped = simulate(HCMPC(hard), x0, 10)
    assert stopped.status == "infeasible" and stopped.steps == 0
    soft = dataclasses.replace(hard, soft_X1=SoftSet(soft=True))
    run = simulate(HCMPC(soft), x0, 10, keep_solutions=True)
    assert run.success and run.steps == 10 and run.slacks[0] > 0.1
    # no LP decides a nonlinear model's hard feasibility: said, not guessed
    assert run.solutions[0].penalty_check is PenaltyCheck.UNKNOWN
    assert "a constraint was relaxed (slack" in run.solutions[0].message
    assert run.solutions[-1].penalty_check is PenaltyCheck.EXACT and run.slacks[-1] == 0.0
