"""Every outcome labelled truthfully (issue 10, item 4; issue 14, item 2).

The solution check of ``BuiltSolver.solve``, the distinct ``acceptable`` and
``inaccurate`` statuses, infeasibility confirmed (or refuted) by an LP, and
the option tables every backend declares.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hcmpc import HCMPC, simulate
from hcmpc.examples import double_integrator, scalar
from hcmpc.exceptions import ConfigError
from hcmpc.solution import Solution, Status
from hcmpc.solvers import backend_names, build_solver, get_backend
from hcmpc.solvers.base import BuiltSolver
from hcmpc.solvers.fatrop_ import map_status as fatrop_status
from hcmpc.solvers.ipopt_ import map_status as ipopt_status
from hcmpc.solvers.osqp_ import map_status as osqp_status
from hcmpc.solvers.recall import ActiveSetRecall

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
NO_COMPILE = {"fatrop": {"compile": False}, "ipopt-compiled": {"compile": False}}


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HCMPC_CACHE_DIR", str(tmp_path_factory.mktemp("hcmpc-cache")))
        yield


# ----------------------------------------------------------------------------- statuses
def test_only_optimal_is_success() -> None:
    assert [s for s in Status if s.success] == [Status.OPTIMAL]
    assert Status.ACCEPTABLE.value == "acceptable" and Status.INACCURATE.value == "inaccurate"


@pytest.mark.parametrize("mapper, code", [
    (ipopt_status, "Solved_To_Acceptable_Level"),
    (fatrop_status, 3),  # StopAtAcceptablePoint
    (osqp_status, "solved inaccurate"),
])
def test_acceptable_levels_are_not_optimal(mapper, code) -> None:
    assert mapper(code) is Status.ACCEPTABLE


def test_ipopt_acceptable_level_is_reported_as_such() -> None:
    solver = build_solver(scalar.problem(11, 4).hc(), "ipopt", tol=1e-30, acceptable_tol=0.1,
                          acceptable_iter=1)
    sol = solver.solve(scalar.X0, check=False)
    assert sol.status is Status.ACCEPTABLE and not sol.success
    assert sol.raw_status == "Solved_To_Acceptable_Level" and np.isnan(sol.value)


class _Tampered(BuiltSolver):
    """A backend that claims optimality for a corrupted copy of a correct solution."""

    backend_name = "tampered"

    def __init__(self, inner: BuiltSolver, edit) -> None:
        self.problem, self._inner, self._edit = inner.problem, inner, edit

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        return self._edit(self._inner._solve(x0, warm_start))


@pytest.mark.parametrize("edit, words", [
    (lambda s: dataclasses.replace(s, states=s.states + np.eye(s.states.shape[0], 1, k=-3)),
     # x_3 + 1 breaks x_3 = f(x_2, u_2) by 1 and x_4 = f(x_3, u_3) by A = 1.5: the worst
     "dynamics residual .* at x_4 = f\\(x_3, u_3\\)"),
    (lambda s: dataclasses.replace(s, value=s.value * 1.01), "backend value .* differs"),
    (lambda s: dataclasses.replace(s, inputs=s.inputs * 0 + 6.0,
                                   states=s.states * 0 + 6.0),
     "constraint (U|X1) violated"),
    (lambda s: dataclasses.replace(s, states=s.states[:-1]), None),
])
def test_a_solution_failing_the_check_is_not_optimal(edit, words) -> None:
    solver = _Tampered(build_solver(scalar.problem(5, 3).hc(), "daqp"), edit)
    sol = solver.solve(scalar.X0, check=False)
    if words is None:  # wrong shapes: a solver error, not a trajectory
        assert sol.status is Status.SOLVER_ERROR
        return
    assert sol.status is Status.INACCURATE and not sol.success
    assert sol.raw_status == "exitflag 1"  # the backend's own word is kept
    assert re.search(words, sol.message), sol.message


def test_the_reported_value_is_the_cost_of_the_reported_trajectory() -> None:
    sol = build_solver(double_integrator.problem(12, 5).hc(), "ipopt").solve(double_integrator.X0)
    x, u = sol.states[:-1], sol.inputs
    assert sol.value == pytest.approx(float(np.sum(10 * x * x) + np.sum(u * u)), rel=1e-12)
    np.testing.assert_allclose(sol.stage_costs, 10 * (x * x).sum(1) + (u * u).sum(1))


@pytest.mark.parametrize("backend", ["daqp", "daqp-fast", "osqp", "ipopt", "fatrop",
                                     "ipopt-compiled"])
def test_infeasibility_is_confirmed_and_located(backend: str) -> None:
    solver = build_solver(scalar.problem(11, 4).hc(), backend, **NO_COMPILE.get(backend, {}))
    sol = solver.solve([7.0], check=False)  # |1.5 * 7 + u| >= 5.5 for every u in U
    assert sol.status is Status.INFEASIBLE, (sol.status, sol.message)
    assert "first infeasible predicted state x_1 (constraint X1)" in sol.message
    assert sol.raw_status


@pytest.mark.parametrize("backend, N", [("daqp", 60), ("daqp", 100), ("osqp", 100)])
def test_a_numerical_failure_on_a_feasible_problem_is_not_infeasibility(backend: str,
                                                                         N: int) -> None:
    # plain condensing: cond(H) ~ 1.5^(2N), the QP solver fails on a feasible problem
    solver = build_solver(scalar.problem(N, 4).hc(), backend, prestabilise=False)
    sol = solver.solve(scalar.X0, check=False)
    assert sol.status in (Status.NUMERICAL_ERROR, Status.MAX_ITERATIONS, Status.INACCURATE)
    if "infeasib" in sol.raw_status:
        assert "LP finds the constraints feasible" in sol.message


# ----------------------------------------------------------------------------- options
def _wrong(kind: str):
    return {"float": "1e-3", "int": 2.5, "bool": "yes", "str": 3, "flags": "-O2",
            "dict": 3, "number-or-str": [1]}[kind]


def _problem_for(backend: str):
    return scalar.problem(5, 3).hc()


@pytest.mark.parametrize("backend", backend_names())
def test_every_backend_rejects_unknown_options(backend: str) -> None:
    # IPOPT's pass-through names outside hcmpc's table are refused as not data (issue 20)
    with pytest.raises(ConfigError, match=f"unknown {backend} backend options .*no_such|"
                                          f"no_such_option: refused: not one of the {backend}"):
        build_solver(_problem_for(backend), backend, no_such_option=1)


@pytest.mark.parametrize("backend, name", [
    (b, name) for b in backend_names() for name in get_backend(b).options])
def test_every_backend_rejects_wrong_types(backend: str, name: str) -> None:
    spec = get_backend(backend).options[name]
    with pytest.raises(ConfigError, match=f"solver\\.options\\.{name}: expected"):
        build_solver(_problem_for(backend), backend, **{name: _wrong(spec.kind)})


@pytest.mark.parametrize("backend, name, value", [
    ("ipopt", "max_iter", 2.5), ("ipopt", "ipopt.tol", "1e-8"), ("ipopt", "print_level", True),
    ("ipopt-compiled", "ipopt.max_iter", "100"), ("fatrop", "fatrop.max_iter", "3"),
    ("fatrop", "flags", "-O2"), ("fatrop", "compile", "no"), ("osqp", "polishing", 1),
    ("daqp", "iter_limit", 2.5), ("rti", "init_backend", "daqp"),
])
def test_pass_through_and_named_values_are_typed(backend: str, name: str, value) -> None:
    with pytest.raises(ConfigError, match="solver\\.options"):
        build_solver(_problem_for(backend), backend, **{name: value})


def test_integers_are_accepted_for_real_options() -> None:
    sol = build_solver(scalar.problem(5, 3).hc(), "ipopt", max_cpu_time=100,
                       acceptable_tol=1).solve(scalar.X0, check=False)
    assert sol.raw_status


# ----------------------------------------------------------------------------- recall
def test_recall_does_not_change_the_closed_loop() -> None:
    fam = double_integrator.problem(30, 15)
    runs = {}
    for recall in (True, False):
        res = simulate(HCMPC(fam, backend="daqp-fast", options={"recall": recall}),
                       double_integrator.X0, 40, keep_solutions=True)
        assert res.success
        runs[recall] = res
    assert runs[True].closed_loop_cost == pytest.approx(runs[False].closed_loop_cost, rel=1e-11)
    np.testing.assert_allclose(runs[True].states, runs[False].states, atol=1e-10)
    hits = sum(s.raw_status == "recall" for s in runs[True].solutions)
    assert hits >= len(runs[True].solutions) // 2  # the common closed-loop step
    assert not any(s.raw_status == "recall" for s in runs[False].solutions)


@settings(deadline=None)
@given(x=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
       seed=st.integers(0, 2**32 - 1))
def test_recall_returns_the_optimum_or_nothing(x: list[float], seed: int) -> None:
    solver = build_solver(double_integrator.problem(10, 5).hc(), "daqp", recall=False)
    x0 = double_integrator.X0 + 0.3 * np.array(x)
    ref = solver.solve(x0, check=False)
    rng = np.random.default_rng(seed)
    recall = ActiveSetRecall(solver.qp)
    guesses = [rng.random(recall.m) < 0.05]
    if ref.success:
        guesses.append(ref.active_set)
    for guess in guesses:
        hit = recall.solve(x0, guess)
        if hit is None:
            continue
        assert ref.success
        assert hit.value == pytest.approx(ref.value, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(hit.states, ref.states, atol=1e-8)
    if ref.success:  # the optimal active set is always recalled
        assert recall.solve(x0, ref.active_set) is not None
