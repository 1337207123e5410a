"""Backends agree with each other and with an exact active-set enumeration."""

import itertools

import numpy as np
import pytest

from hcmpc import HCMPC, BackendUnavailableError, ConfigError, InfeasibleError
from hcmpc.examples import double_integrator, scalar
from hcmpc.solution import Status
from hcmpc.solvers import backend_names, build_solver
from hcmpc.solvers.ipopt_ import map_status
from hcmpc.transcription.condensed import condense

X0_SET = scalar.X0_SET


def brute_force_value(problem, x0):
    """Exact QP optimum by enumerating active sets (KKT + feasibility + dual signs)."""
    qp = condense(problem)
    n = qp.n_var
    eye = np.eye(n)
    A = np.vstack([eye, -eye, qp.G])
    b = np.concatenate([qp.ub, -qp.lb, qp.rhs(x0)])
    f = qp.F @ x0
    best = None
    for k in range(n + 1):
        for rows in itertools.combinations(range(A.shape[0]), k):
            GA = A[list(rows)]
            if k and np.linalg.matrix_rank(GA) < k:
                continue
            K = np.block([[qp.H, GA.T], [GA, np.zeros((k, k))]])
            sol = np.linalg.solve(K, np.concatenate([-f, b[list(rows)]]))
            U, lam = sol[:n], sol[n:]
            if np.all(A @ U <= b + 1e-9) and np.all(lam >= -1e-9):
                value = qp.value(U, x0)
                best = value if best is None else min(best, value)
    return best


@pytest.mark.parametrize("x0", X0_SET)
def test_scalar_value_daqp_ipopt_bruteforce(x0):
    problem = scalar.problem(5, 3)
    daqp_value = HCMPC(problem, backend="daqp").solve([x0]).value
    ipopt_value = HCMPC(problem, backend="ipopt").solve([x0]).value
    exact = brute_force_value(problem.hc(), np.array([x0]))
    assert daqp_value == pytest.approx(exact, rel=1e-8)
    assert ipopt_value == pytest.approx(exact, rel=1e-8)


@pytest.mark.parametrize("backend", ["daqp", "osqp", "ipopt"])
def test_backends_agree_on_double_integrator(backend):
    problem = double_integrator.problem(12, 5)
    reference = HCMPC(problem, backend="daqp").solve(double_integrator.X0)
    sol = HCMPC(problem, backend=backend).solve(double_integrator.X0)
    assert sol.success and sol.status is Status.OPTIMAL
    assert sol.value == pytest.approx(reference.value, rel=1e-6)
    assert sol.inputs.shape == (12, 2) and sol.states.shape == (13, 4)
    assert sol.stage_costs.sum() == pytest.approx(sol.value)


def test_solution_fields_and_warm_start():
    mpc = HCMPC(scalar.problem(5, 3))
    first = mpc.solve([5.0])
    again = mpc.solve([4.9], warm_start=first)
    assert again.success and again.iterations >= 0 and again.solve_time >= 0
    assert again.first_input.shape == (1,)
    assert np.all(np.isfinite(again.states))


def test_infeasible_names_problem_state_and_stage():
    mpc = HCMPC(scalar.problem(5, 3))
    with pytest.raises(InfeasibleError, match=r"HC\(N=5, Ntilde=3\) is infeasible at x = \[7\.\].*x_1") as err:
        mpc.solve([7.0])
    assert err.value.problem == "HC(N=5, Ntilde=3)"
    failed = mpc.solve([7.0], check=False)
    assert not failed.success and failed.status is Status.INFEASIBLE and np.isnan(failed.value)


def test_ipopt_reports_infeasible():
    mpc = HCMPC(scalar.problem(5, 3), backend="ipopt")
    sol = mpc.solve([7.0], check=False)
    assert not sol.success
    assert sol.status in (Status.INFEASIBLE, Status.NUMERICAL_ERROR, Status.SOLVER_ERROR)


def test_unknown_backend_lists_available():
    with pytest.raises(BackendUnavailableError, match="available: .*daqp"):
        HCMPC(scalar.problem(5, 3), backend="cplex")
    assert {"daqp", "osqp", "ipopt"} <= set(backend_names())


def test_qp_backend_rejects_nonlinear_problem():
    from hcmpc.examples import quadrotor

    with pytest.raises(ConfigError, match="linear-quadratic problems only"):
        build_solver(quadrotor.problem(5, 2).hc(), "daqp")


@pytest.mark.parametrize("raw, status", [
    ("Solve_Succeeded", Status.OPTIMAL),
    ("Infeasible_Problem_Detected", Status.INFEASIBLE),
    ("Maximum_Iterations_Exceeded", Status.MAX_ITERATIONS),
    ("Something_New", Status.SOLVER_ERROR),
])
def test_ipopt_status_mapping(raw, status):
    assert map_status(raw) is status


def test_daqp_unknown_exitflag_is_solver_error():
    from hcmpc.solvers.daqp_ import _STATUS

    assert Status.from_code(_STATUS, -99) is Status.SOLVER_ERROR
    assert Status.from_code(_STATUS, "garbage") is Status.SOLVER_ERROR
    assert Status.from_code(_STATUS, 1) is Status.OPTIMAL
    assert Status.SOLVER_ERROR.success is False


def test_auxiliary_solvers_are_cached():
    mpc = HCMPC(scalar.problem(6, 3))
    assert mpc.uc(2) is mpc.uc(2)
    assert mpc.tail() is mpc.hc(3, 3)
    assert mpc.value_uc(0, [1.0]) == 0.0
    assert mpc.value_uc(2, [1.0]) == pytest.approx(mpc.uc(2).solve([1.0]).value)
