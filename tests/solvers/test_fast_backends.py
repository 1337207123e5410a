"""The fast backends (fatrop, ipopt-compiled, rti, daqp-fast) against the reference backends.

Compiled kernels go to a per-module temporary cache, so the first build of
each problem compiles (a few seconds) and later builds are cache hits. No
test asserts a timing.
"""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest
from solver_models import pendulum

from hcmpc import HCMPC, simulate
from hcmpc.examples import double_integrator, quadrotor
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.solution import Status
from hcmpc.solvers import backend_names, build_solver, codegen
from hcmpc.solvers.fatrop_ import map_status
from hcmpc.solvers.rti import map_hpipm_status

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("hcmpc-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HCMPC_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="module")
def quad() -> HCMPCProblem:
    return quadrotor.problem(6, 3)


@pytest.fixture(scope="module")
def quad_solvers(quad: HCMPCProblem) -> dict:
    ocp = quad.hc()
    return {name: build_solver(ocp, name) for name in ("ipopt", "fatrop", "ipopt-compiled")}


def _agree(a, b, rel: float = 1e-6, inputs_atol: float = 1e-3) -> None:
    assert a.success and b.success, (a.raw_status, b.raw_status)
    assert a.value == pytest.approx(b.value, rel=rel)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=inputs_atol)
    # states are each solver's own prediction, starting at the given state
    np.testing.assert_array_equal(a.states[0], b.states[0])
    np.testing.assert_allclose(a.states, b.states, atol=10 * inputs_atol)


def test_registered() -> None:
    names = backend_names()
    for name in ("fatrop", "ipopt-compiled", "rti", "daqp-fast"):
        assert name in names


# ----------------------------------------------------------------------------- fatrop / ipopt
def test_fatrop_matches_ipopt_on_the_quadrotor(quad_solvers: dict) -> None:
    ref = quad_solvers["ipopt"].solve(quadrotor.X0)
    sol = quad_solvers["fatrop"].solve(quadrotor.X0)
    _agree(sol, ref)
    assert quad_solvers["fatrop"].compiled
    # warm-started from the reference: same optimum
    warm = quad_solvers["fatrop"].solve(quadrotor.X0, warm_start=ref)
    _agree(warm, ref)
    # the obstacle constraint is active and held
    assert quadrotor.obstacle_distance(sol.states[1:]).min() >= np.sqrt(0.35) - 1e-6


def test_ipopt_compiled_matches_ipopt(quad_solvers: dict) -> None:
    ref = quad_solvers["ipopt"].solve(quadrotor.X0)
    sol = quad_solvers["ipopt-compiled"].solve(quadrotor.X0)
    _agree(sol, ref, rel=1e-9, inputs_atol=1e-6)


def test_fatrop_matches_qp_solution_on_the_double_integrator() -> None:
    # linear: velocity polytope on every state (terminal rows), CBFs on the first ones
    ocp = double_integrator.problem(8, 4).hc()
    ref = build_solver(ocp, "daqp").solve(double_integrator.X0)
    ipopt = build_solver(ocp, "ipopt").solve(double_integrator.X0)
    sol = build_solver(ocp, "fatrop").solve(double_integrator.X0)
    _agree(sol, ref)
    _agree(sol, ipopt)


def test_fatrop_pendulum_with_polytope_inputs_and_nonlinear_cbf() -> None:
    ocp = pendulum().hc()
    x0 = np.array([1.2, -0.3])
    ref = build_solver(ocp, "ipopt").solve(x0)
    sol = build_solver(ocp, "fatrop").solve(x0)
    _agree(sol, ref)
    comp = build_solver(ocp, "ipopt-compiled").solve(x0)
    _agree(comp, ref, rel=1e-9, inputs_atol=1e-6)


def test_fatrop_closed_loop_equals_ipopt_closed_loop(quad: HCMPCProblem) -> None:
    ref = simulate(HCMPC(quad, backend="ipopt"), quadrotor.X0, 12)
    fat = simulate(HCMPC(quad, backend="fatrop"), quadrotor.X0, 12)
    assert ref.success and fat.success
    assert fat.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-6)
    assert fat.constraint_violation_max <= 1e-6


# ----------------------------------------------------------------------------- rti
def test_rti_tracks_the_converged_closed_loop(quad: HCMPCProblem) -> None:
    conv = simulate(HCMPC(quad, backend="fatrop"), quadrotor.X0, 15, keep_solutions=True)
    rti_mpc = HCMPC(quad, backend="rti")
    assert rti_mpc.solver.is_approximate is True
    rti = simulate(rti_mpc, quadrotor.X0, 15, keep_solutions=True)
    assert rti.success, rti.message
    # at this short horizon (N = 6, obstacle active) one SQP step per sample costs about
    # 0.1 % in closed loop and violates the obstacle by ~1e-5 (linearisation error); the
    # benchmark at N = 17 is much closer (docs/benchmarks.md)
    assert rti.closed_loop_cost == pytest.approx(conv.closed_loop_cost, rel=5e-3)
    assert rti.constraint_violation_max <= 1e-4
    np.testing.assert_allclose(rti.states, conv.states, atol=0.1)
    assert rti.solutions[0].raw_status.startswith("rti-init (ipopt)")
    assert all(s.raw_status.startswith("rti: hpipm") for s in rti.solutions[1:])
    # an RTI solution is a consistent trajectory: states are the rollout of its inputs
    sol = rti.solutions[-1]
    states, stage = rti_mpc.solver.rollout(sol.x0, sol.inputs)
    np.testing.assert_allclose(sol.states, states, atol=1e-12)
    assert sol.value == pytest.approx(float(np.sum(stage)))


def test_rti_is_exact_on_a_linear_quadratic_problem() -> None:
    # one Gauss-Newton step solves a QP exactly: RTI equals DAQP along the closed loop,
    # up to HPIPM's residual tolerances (1e-6 by default, tighter on request)
    fam = double_integrator.problem(8, 4)
    ref = simulate(HCMPC(fam, backend="daqp"), double_integrator.X0, 10)
    rti = simulate(HCMPC(fam, backend="rti"), double_integrator.X0, 10)
    assert rti.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-5)
    tight = {"hpipm": {"res_g_max": 1e-8, "res_b_max": 1e-8, "res_d_max": 1e-8,
                       "res_m_max": 1e-8}}
    rti = simulate(HCMPC(fam, backend="rti", options=tight), double_integrator.X0, 10)
    assert rti.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-8)


def test_rti_falls_back_to_a_converged_solve_when_the_qp_fails(quad: HCMPCProblem) -> None:
    ocp = quad.hc()
    ref = build_solver(ocp, "ipopt").solve(quadrotor.X0)
    x1 = ocp.dynamics.step(quadrotor.X0, ref.first_input)
    from hcmpc.trajectory import shift

    ws = shift(ref, ocp.dynamics.step)
    strict = build_solver(ocp, "rti", hpipm={"iter_max": 1}, fallback=False)
    failed = strict.solve(x1, warm_start=ws, check=False)
    assert failed.status is Status.MAX_ITERATIONS and failed.raw_status.startswith("rti: hpipm")
    lenient = build_solver(ocp, "rti", hpipm={"iter_max": 1})
    sol = lenient.solve(x1, warm_start=ws)
    assert sol.raw_status.startswith("rti-fallback (ipopt)")
    _agree(sol, build_solver(ocp, "ipopt").solve(x1, warm_start=ws), rel=1e-9, inputs_atol=1e-6)


# ----------------------------------------------------------------------------- fallbacks
def test_missing_compiler_falls_back_to_interpreted(monkeypatch: pytest.MonkeyPatch,
                                                    caplog: pytest.LogCaptureFixture,
                                                    tmp_path) -> None:
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    assert codegen.find_compiler() is None
    ocp = pendulum(6, 3).hc()
    x0 = np.array([0.8, 0.2])
    with caplog.at_level(logging.INFO, logger="hcmpc.solvers"):
        fat = build_solver(ocp, "fatrop")
        rti = build_solver(ocp, "rti")
    assert not fat.compiled and not rti.compiled
    assert any("no C compiler" in rec.getMessage() for rec in caplog.records)
    assert not (tmp_path / "empty").exists() or not list((tmp_path / "empty").glob("*.so"))
    ref = build_solver(ocp, "ipopt").solve(x0)
    _agree(fat.solve(x0), ref)
    step = rti.solve(x0, warm_start=ref)
    assert step.success and step.raw_status.startswith("rti: hpipm")


def test_compile_failure_falls_back(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="hcmpc.solvers.codegen"):
        lib = codegen.compile_library("this is not C", "broken", ("-O2",), compiler="gcc")
    assert lib is None
    assert any("compiling broken failed" in rec.getMessage() for rec in caplog.records)


def test_compiled_library_is_cached(cache_dir) -> None:
    ocp = pendulum(5, 3).hc()
    first = build_solver(ocp, "fatrop")
    second = build_solver(ocp, "fatrop")
    assert first.library is not None and second.library is not None
    assert second.library.cache_hit and second.library.compile_time == 0.0
    assert second.library.path == first.library.path
    assert str(first.library.path).startswith(str(cache_dir))
    other = build_solver(ocp, "fatrop", flags=("-O1",))
    assert other.library.path != first.library.path


# ----------------------------------------------------------------------------- statuses, options
def test_status_mapping() -> None:
    assert map_status(0) is Status.OPTIMAL
    assert map_status(1) is Status.MAX_ITERATIONS
    assert map_status(4) is Status.INFEASIBLE
    for unknown in (11, 12345, -7, "garbage", None):
        assert map_status(unknown) is Status.SOLVER_ERROR
    assert map_hpipm_status(0) is Status.OPTIMAL
    assert map_hpipm_status(1) is Status.MAX_ITERATIONS
    for unknown in (5, 99, "x", None):
        assert map_hpipm_status(unknown) is Status.SOLVER_ERROR


def test_fatrop_iteration_limit_is_reported(quad: HCMPCProblem) -> None:
    solver = build_solver(quad.hc(), "fatrop", max_iter=2)
    sol = solver.solve(quadrotor.X0, check=False)
    assert not sol.success
    assert sol.status is Status.MAX_ITERATIONS
    assert "MaxIterExceeded" in sol.raw_status


def test_unknown_options_are_rejected() -> None:
    ocp = pendulum(5, 3).hc()
    with pytest.raises(ConfigError, match="unknown fatrop backend options"):
        build_solver(ocp, "fatrop", tolerance=1e-6)
    with pytest.raises(ConfigError, match="unknown rti backend options"):
        build_solver(ocp, "rti", qp="osqp")
    with pytest.raises(ConfigError, match="unknown daqp-fast backend options"):
        build_solver(double_integrator.problem(5, 3).hc(), "daqp-fast", eps=1.0)


# ----------------------------------------------------------------------------- daqp-fast
def test_daqp_fast_equals_daqp_in_closed_loop() -> None:
    fam = double_integrator.problem(20, 10)
    ref = simulate(HCMPC(fam, backend="daqp"), double_integrator.X0, 30)
    fast = simulate(HCMPC(fam, backend="daqp-fast"), double_integrator.X0, 30)
    assert fast.success
    assert fast.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-10)
    np.testing.assert_allclose(fast.values, ref.values, rtol=1e-10)
    np.testing.assert_allclose(fast.states, ref.states, atol=1e-10)


def test_daqp_fast_rejects_nonlinear_problems(quad: HCMPCProblem) -> None:
    with pytest.raises(ConfigError, match="linear-quadratic"):
        build_solver(quad.hc(), "daqp-fast")
