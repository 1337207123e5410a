import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.examples import double_integrator, quadrotor, scalar


def test_scalar_closed_loop_records_everything():
    mpc = HCMPC(scalar.problem(5, 3))
    run = simulate(mpc, [5.0], 200, stop_at_convergence=False)
    assert run.success and run.steps == 200
    assert run.states.shape == (201, 1) and run.inputs.shape == (200, 1)
    assert run.values[0] == pytest.approx(mpc.solve([5.0]).value)
    assert not run.truncated and run.converged_step is not None
    assert run.closed_loop_cost == pytest.approx(run.stage_costs[: run.converged_step].sum())
    assert run.constraint_violation_max <= 1e-9
    stats = run.solve_time_stats()
    assert stats["max"] >= stats["median"] > 0
    # the whole step's wall time, measured around the solve: never below the solver's own
    assert run.step_times.shape == run.solve_times.shape == (200,)
    assert np.all(run.step_times >= run.solve_times) and run.step_time_stats()["max"] > 0
    assert "step wall time [ms]" in run.summary() and "solver's own time [ms]" in run.summary()
    short = simulate(mpc, [5.0], 200)  # stops at convergence by default, same J
    assert short.steps == run.converged_step < 200 and short.converged_step == run.converged_step
    assert short.closed_loop_cost == pytest.approx(run.closed_loop_cost, rel=1e-12)
    assert np.allclose(short.states, run.states[: short.steps + 1])


def test_infeasible_closed_loop_stops_cleanly():
    mpc = HCMPC(scalar.problem(5, 3))
    run = simulate(mpc, [7.0], 10)
    assert run.status == "infeasible" and run.failed_step == 0
    assert run.failed_state.tolist() == [7.0]
    assert run.steps == 0 and run.states.shape == (1, 1)
    assert "x_1" in run.message


@pytest.mark.parametrize("Ntilde", [2, 8, 15, 19])
def test_double_integrator_cbf_and_velocity_hold(Ntilde):
    problem = double_integrator.problem(20, Ntilde)
    run = simulate(HCMPC(problem), double_integrator.X0, 120)
    assert run.success and run.residual_norm < 1e-4
    x = run.states
    h = x[:, :2] @ double_integrator.CBF_A[:, :2].T + double_integrator.CBF_B
    assert np.all(h[1:] >= (1 - double_integrator.GAMMA) * h[:-1] - 1e-9)
    assert np.all(np.abs(x[:, 2]) + np.abs(x[:, 3]) <= 2.0 + 1e-9)


QUAD_CONFIGS = [("HC", 17, 17 - m) for m in (3, 7, 11, 15)] + [("MPC", 17, None)]


@pytest.mark.slow
@pytest.mark.parametrize("kind, N, Ntilde", QUAD_CONFIGS)
def test_quadrotor_lands_and_avoids_obstacle(kind, N, Ntilde):
    problem = quadrotor.problem(N, Ntilde) if kind == "HC" else quadrotor.fully_constrained(N)
    run = simulate(HCMPC(problem, backend="sqp"), quadrotor.X0, 100)
    assert run.success, run.message
    assert np.linalg.norm(run.states[-1, :3]) <= 1e-3
    assert quadrotor.obstacle_distance(run.states).min() >= np.sqrt(0.35) - 1e-6
