"""The compiled SQP backend (``sqp``) against IPOPT and the exact QP backends.

Kernels go to a per-module temporary cache; the quadrotor's libraries are
built once for the module (one per kernel set, shared by every horizon). No
test asserts a timing.
"""

from __future__ import annotations

import numpy as np
import pytest
from solver_models import pendulum

from hcmpc import HCMPC, simulate
from hcmpc.trajectory import shift
from hcmpc.examples import double_integrator, quadrotor
from hcmpc.problem import HCMPCProblem
from hcmpc.solution import Status
from hcmpc.solvers import build_solver
from hcmpc.solvers.sqp import SQPSolver
from hcmpc.transcription.sqp_kernels import hpipm_paths

pytestmark = pytest.mark.skipif(hpipm_paths() is None, reason="CasADi ships no HPIPM here")


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("hcmpc-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HCMPC_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="module")
def quad() -> HCMPCProblem:
    return quadrotor.problem(6, 3)


def _same(a, b, rel: float = 1e-9) -> None:
    assert a.success and b.success, (a.raw_status, a.message, b.raw_status)
    assert a.value == pytest.approx(b.value, rel=rel)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-5)


def test_quadrotor_matches_ipopt_cold_and_along_a_closed_loop(quad: HCMPCProblem) -> None:
    ocp = quad.hc()
    sqp, ipopt = build_solver(ocp, "sqp"), build_solver(ocp, "ipopt")
    assert isinstance(sqp, SQPSolver) and sqp.compiled
    cold = sqp.solve(quadrotor.X0)  # from x0 held, zero input: no fallback needed here
    assert cold.raw_status.startswith("sqp: converged"), cold.raw_status
    _same(cold, ipopt.solve(quadrotor.X0))
    run = simulate(HCMPC(quad, backend="sqp"), quadrotor.X0, 12, keep_solutions=True)
    assert run.success
    for sol in run.solutions[1:]:
        assert sol.raw_status.startswith("sqp: converged"), sol.raw_status
        _same(sol, ipopt.solve(sol.x0, warm_start=sol))  # the same local optimum


def test_optimal_warm_start_with_multipliers_needs_no_qp(quad: HCMPCProblem) -> None:
    sqp = build_solver(quad.hc(), "sqp")
    sol = sqp.solve(quadrotor.X0)
    mult = sol.multipliers
    assert mult is not None and mult.dynamics.shape == (6, 12)
    assert len(mult.rows) == 7 and all(np.all(r >= 0.0) for r in mult.rows)
    again = sqp.solve(quadrotor.X0, warm_start=sol)
    assert again.raw_status.startswith("sqp: converged (0 iterations"), again.raw_status
    assert again.value == pytest.approx(sol.value, rel=1e-12)
    # without the multipliers the KKT test fails at the same primal point: one QP
    fields = ("status", "value", "inputs", "states", "stage_costs", "solve_time", "iterations",
              "raw_status", "problem", "x0")
    bare = sqp.solve(quadrotor.X0,
                     warm_start=type(sol)(**{f: getattr(sol, f) for f in fields}))
    assert not bare.raw_status.startswith("sqp: converged (0 iterations")


def test_shift_moves_the_multipliers_one_stage(quad: HCMPCProblem) -> None:
    sol = build_solver(quad.hc(), "sqp").solve(quadrotor.X0)
    shifted = shift(sol, quad.dynamics.step)
    assert shifted.multipliers is not None and sol.multipliers is not None
    np.testing.assert_array_equal(shifted.multipliers.dynamics[:-1], sol.multipliers.dynamics[1:])
    np.testing.assert_array_equal(shifted.multipliers.states[:-1], sol.multipliers.states[1:])


def test_pendulum_polytope_inputs_and_linked_cbf() -> None:
    fam = pendulum()
    for ocp in (fam.hc(), fam.uc(5), fam.hc(6, 3)):
        x0 = np.array([0.8, -0.4])
        _same(build_solver(ocp, "sqp").solve(x0), build_solver(ocp, "ipopt").solve(x0), 1e-8)


def test_linear_quadratic_equals_daqp() -> None:
    fam = double_integrator.problem(12, 6)
    ocp = fam.hc()
    x0 = np.asarray(double_integrator.X0, dtype=float)
    sol = build_solver(ocp, "sqp").solve(x0)
    _same(sol, build_solver(ocp, "daqp").solve(x0), 1e-10)


def test_one_library_per_kernel_set_for_every_horizon(quad: HCMPCProblem, cache_dir) -> None:
    before = set((cache_dir / "kernels").glob("hcmpc_sqp_kernels_*.so")) \
        if (cache_dir / "kernels").exists() else set()
    solvers = [build_solver(quad.hc(n, nt), "sqp") for n, nt in ((4, 2), (5, 3), (7, 4))]
    solvers += [build_solver(quad.uc(m), "sqp") for m in (1, 3, 6)]
    libs = {s.library.path for s in solvers if s.library is not None}
    assert len(libs) == 2  # one with the X1 rows, one without any path rows
    after = set((cache_dir / "kernels").glob("hcmpc_sqp_kernels_*.so"))
    assert len(after - before) <= 2


def test_iteration_limit_falls_back_or_fails(quad: HCMPCProblem) -> None:
    ocp = quad.hc()
    fallback = build_solver(ocp, "sqp", max_iter=1)
    sol = fallback.solve(quadrotor.X0)
    assert sol.success and sol.raw_status.startswith("sqp-fallback (ipopt)"), sol.raw_status
    assert "iteration limit" in sol.message
    strict = build_solver(ocp, "sqp", max_iter=1, fallback=False)
    fail = strict.solve(quadrotor.X0, check=False)
    assert fail.status is Status.MAX_ITERATIONS and "KKT residuals" in fail.message


def test_hpipm_only_gives_the_same_optimum(quad: HCMPCProblem) -> None:
    ocp = quad.hc()
    a = build_solver(ocp, "sqp").solve(quadrotor.X0)
    b = build_solver(ocp, "sqp", active_set=False, hpipm_mode="robust").solve(quadrotor.X0)
    _same(a, b, 1e-9)


def test_certification_uses_the_fast_backend_automatically(quad: HCMPCProblem) -> None:
    mpc = HCMPC(quad, backend="ipopt")
    assert mpc.aux_backend == "sqp" and mpc.aux_backend_auto
    assert mpc.uc(3).backend_name == "sqp"
    assert mpc.certifying().solver.backend_name == "sqp"
    chosen = HCMPC(quad, backend="ipopt", aux_backend="ipopt")
    assert chosen.certifying() is chosen and chosen.uc(3).backend_name == "ipopt"
