"""Compiled exports run the same closed loops as the Python controller (to 1e-8)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC, MPC, export
from hcmpc.compilation import find_compiler
from hcmpc.examples import double_integrator, scalar
from hcmpc.export.build import CompiledController
from hcmpc.export.csource import CFLAGS
from hcmpc.export.verify import INPUT_TOL, check_trajectory, refused_state
from hcmpc.solution import Status

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")

DI_X0 = [-0.8, 0.6, -0.45, 0.65]


@pytest.fixture(scope="module")
def di_export(tmp_path_factory):
    mpc = HCMPC(double_integrator.problem(20, 10))
    return mpc, export(mpc, tmp_path_factory.mktemp("di"), x0=DI_X0, steps=80)


def test_double_integrator_matches_python_from_five_states_and_refuses_alike(di_export):
    _, result = di_export
    checks = result.verification.checks
    assert result.passed
    feasible = [c for c in checks if c.python_status == "completed"]
    assert len(feasible) == 5 and all(c.steps > 10 for c in feasible)
    assert max(c.input_error for c in checks) <= INPUT_TOL
    refused = [c for c in checks if c.python_status == "infeasible"]
    assert len(refused) == 1 and refused[0].c_status == "infeasible"


def test_readme_carries_hashes_and_verification(di_export):
    _, result = di_export
    text = (result.folder / "README.md").read_text()
    assert result.data_hash in text
    assert "Verification passed" in text
    assert "Nothing here is certified" in text  # no report was passed


def test_non_finite_state_is_refused(di_export):
    _, result = di_export
    step = result.load().step([np.nan, 0.0, 0.0, 0.0])
    assert step.status == "invalid_state" and step.u is None


def test_another_controller_fails_the_verification(di_export):
    """The comparison can fail: the N = 20 library against an N = 12 Python controller."""
    _, result = di_export
    other = HCMPC(double_integrator.problem(12, 6))
    check = check_trajectory(other, result.load(), np.array(DI_X0), 40)
    assert not check.passed and check.input_error > 1e-4


@pytest.mark.parametrize("backend", ["daqp", "daqp-fast", "osqp"])
def test_every_backend_agrees_with_the_export(backend, tmp_path):
    if backend == "osqp":
        pytest.importorskip("osqp")
    mpc = HCMPC(scalar.problem(5, 3), backend=backend)
    result = export(mpc, tmp_path, states=[[5.0], [-3.0], [1.5]], steps=60)
    assert result.passed, result.verification.to_dict()
    assert result.verification.checks[-1].python_status == "infeasible"


def test_prestabilised_export_matches(tmp_path):
    mpc = HCMPC(scalar.problem(40, 10))
    result = export(mpc, tmp_path, states=[[4.0], [-2.5]], steps=60)
    assert result.data.prestabilised and result.passed


def test_k_segment_schedule_exports(tmp_path):
    from hcmpc.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[2] / "examples/scalar_schedule.toml")
    assert cfg.problem is None
    mpc = MPC(cfg.ocp)
    result = export(mpc, tmp_path, x0=cfg.simulation.x0, steps=40)
    assert result.passed and len(result.verification.checks) == 6


def test_refused_state_is_one_python_refuses():
    mpc = HCMPC(scalar.problem(5, 3))
    x = refused_state(mpc, np.array([1.0]))
    assert x is not None and mpc.solve(x, check=False).status is Status.INFEASIBLE


def test_loaded_library_steps_like_python(di_export):
    mpc, result = di_export
    c = result.load()
    assert isinstance(c, CompiledController)
    step = c.step(DI_X0)
    sol = mpc.solve(DI_X0)
    assert step.success and np.allclose(step.u, sol.first_input, atol=1e-10)
    assert step.value == pytest.approx(sol.value, rel=1e-10)


def _run_check(folder: Path) -> subprocess.CompletedProcess:
    exe = folder / "check"
    subprocess.run([find_compiler(), *CFLAGS, "-o", str(exe), *(str(folder / f) for f in (
        "hcmpc_check.c", "hcmpc_controller.c", "hcmpc_ldp.c")), "-lm"], check=True,
        capture_output=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, check=False)


def test_self_check_replays_the_reference_in_c(di_export, tmp_path):
    _, result = di_export
    proc = _run_check(result.folder)
    assert proc.returncode == 0 and "passed" in proc.stdout
    total = sum(len(c.reference_statuses) for c in result.verification.checks)
    assert f"{total} states" in proc.stdout
    # a wrong reference input makes it fail
    for name in ("hcmpc_controller.c", "hcmpc_controller.h", "hcmpc_ldp.c", "hcmpc_ldp.h"):
        (tmp_path / name).write_text((result.folder / name).read_text())
    text = (result.folder / "hcmpc_check.c").read_text()
    start = text.index("REF_U[")
    head, tail = text[:start], text[start:]
    first = tail.index("{") + 1
    (tmp_path / "hcmpc_check.c").write_text(head + tail[:first] + "\n    1e3 +" + tail[first:])
    bad = _run_check(tmp_path)
    assert bad.returncode == 1 and "FAILED" in bad.stdout


def test_refusals_alone_do_not_pass():
    from hcmpc.export.verify import TrajectoryCheck, Verification

    refused = TrajectoryCheck(x0=(9.0,), steps=0, python_status="infeasible",
                              c_status="infeasible", input_error=0.0, value_error=0.0,
                              iterations=1)
    assert not Verification(checks=(refused,), backend="daqp").passed
    assert not Verification(checks=(), backend="daqp").passed
