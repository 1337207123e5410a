"""The opt-in ``export-c`` backend: the exported library behind the Python controller."""

from __future__ import annotations

import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.compilation import find_compiler
from hcmpc.examples import double_integrator, scalar
from hcmpc.exceptions import InfeasibleError
from hcmpc.solution import Status
from hcmpc.solvers import build_solver, get_backend

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def test_closed_loop_equals_daqp():
    fam = double_integrator.problem(20, 10)
    ours = simulate(HCMPC(fam, backend="export-c"), double_integrator.X0, 80)
    ref = simulate(HCMPC(fam), double_integrator.X0, 80)
    assert ours.success and ours.steps == ref.steps
    np.testing.assert_allclose(ours.inputs, ref.inputs, atol=1e-10)
    assert ours.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-11)


def test_infeasible_state_is_confirmed_and_raised():
    solver = build_solver(scalar.problem(5, 3).hc(), "export-c")
    sol = solver.solve([40.0], check=False)
    assert sol.status is Status.INFEASIBLE and "first infeasible predicted state" in sol.message
    with pytest.raises(InfeasibleError):
        solver.solve([40.0])


def test_library_is_cached_by_content():
    problem = scalar.problem(5, 3).hc()
    first = build_solver(problem, "export-c").library.path
    assert build_solver(problem, "export-c").library.path == first
    assert build_solver(scalar.problem(6, 3).hc(), "export-c").library.path != first


def test_nonlinear_problem_is_not_supported():
    from hcmpc.examples import quadrotor

    assert "linear-quadratic" in get_backend("export-c").supports(quadrotor.problem(4, 2).hc())
