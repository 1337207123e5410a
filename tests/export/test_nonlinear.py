"""The nonlinear export (issue 28): hcmpc's converged SQP as C, against the Python ``sqp`` loop.

One CLI export per example (module fixtures), built by its own ``Makefile`` and called
through ``ctypes``; skipped without a C compiler or ``make``.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hcmpc.cli.main import main
from hcmpc.closed_loop import simulate
from hcmpc.compilation import find_compiler
from hcmpc.config import load_config
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError
from hcmpc.export.build import SQPController
from hcmpc.export.status import C_CODES, INVALID_STATE, SQP_STATUS, decode, table
from hcmpc.solution import Status

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = {"quadrotor": ROOT / "examples/quadrotor.toml",
            "pendulum": ROOT / "examples/pendulum/pendulum.toml"}
needs_cc = pytest.mark.skipif(find_compiler() is None or shutil.which("make") is None,
                              reason="needs a C compiler and make")


def _export(tmp_path_factory, name: str) -> Path:
    out = tmp_path_factory.mktemp(name) / "ctrl"
    assert main(["export", str(EXAMPLES[name]), "--out", str(out), "--json"]) == 0
    for built in out.glob("*.so"):  # the Makefile's library, not the verification's
        built.unlink()
    subprocess.run(["make", "-C", str(out)], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def quadrotor(tmp_path_factory) -> Path:
    return _export(tmp_path_factory, "quadrotor")


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory) -> Path:
    return _export(tmp_path_factory, "pendulum")


def _reference(name: str, **options):
    cfg = load_config(EXAMPLES[name])
    mpc = HCMPC(cfg.problem, backend="sqp", options={"fallback": False, **options})
    return cfg, mpc


def _controller(folder: Path, mpc: HCMPC) -> SQPController:
    p = mpc.problem
    return SQPController(folder / "libhcmpc_controller.so", p.dynamics.nx, p.dynamics.nu, p.N)


@needs_cc
@pytest.mark.parametrize("name", ["quadrotor", "pendulum"])
def test_export_make_and_ctypes_agree_with_the_python_sqp_loop(name, request):
    """Must show: the first input from x0 to 1e-6 and 100 closed-loop steps to 1e-6."""
    folder = request.getfixturevalue(name)
    cfg, mpc = _reference(name)
    c = _controller(folder, mpc)
    x0 = np.asarray(cfg.simulation.x0, dtype=float)
    first = mpc.solve(x0, check=False)
    res = c.step(x0)
    assert res.status is Status.OPTIMAL and first.success
    assert np.max(np.abs(res.u - first.first_input)) <= 1e-6
    c.reset()
    run = simulate(mpc, x0, 100, stop_at_convergence=False)
    assert run.status == "completed" and run.inputs.shape[0] == 100
    x, worst, other_iterations = x0.copy(), 0.0, 0
    for k in range(100):
        step = c.step(x)
        assert step.status is Status.OPTIMAL, k
        worst = max(worst, float(np.max(np.abs(step.u - run.inputs[k]))))
        other_iterations += step.iterations != run.iterations[k]
        x = mpc.problem.dynamics.step(x, step.u)
    assert worst <= 1e-6
    assert other_iterations <= 2  # the same SQP: equal iterations up to round-off ties


@needs_cc
@pytest.mark.parametrize("name", ["quadrotor", "pendulum"])
def test_readme_selfcheck_and_header(name, request):
    folder = request.getfixturevalue(name)
    readme = (folder / "README.md").read_text()
    assert "config sha256" in readme and "## Certificates" in readme
    assert "Verification passed" in readme and "iteration cap" in readme
    for enum, code, _, _ in table(nonlinear=True):
        assert f"`{enum}` | {code} |" in readme
    check = subprocess.run(["make", "-C", str(folder), "check"], capture_output=True, text=True)
    assert check.returncode == 0 and "passed" in check.stdout
    header = (folder / "hcmpc_controller.h").read_text()
    assert "int hcmpc_step(const double *x, double *u, hcmpc_info *info);" in header
    from hcmpc.export.sqp_source import HPIPM_INCLUDES

    from hcmpc.transcription._sqp_driver import source

    solver = (folder / "hcmpc_sqp_solver.c").read_text()
    assert source().replace(HPIPM_INCLUDES, '#include "hcmpc_nohpipm.h"\n') in solver
    other = request.getfixturevalue("pendulum" if name == "quadrotor" else "quadrotor")
    assert (other / "hcmpc_sqp_solver.c").read_text() == solver  # the algorithm is not generated
    _, mpc = _reference(name)
    kernels = (folder / "hcmpc_kernels.c").read_text()
    assert mpc.solver.kernels.source[: -len(source())].split("static const int HC_ROWS")[0] \
        in kernels  # CasADi's code as the backend generates it
    includes = {line.split()[1] for p in folder.glob("*.[ch]")
                for line in p.read_text().splitlines() if line.startswith("#include")}
    assert all(i.startswith('"hcmpc_') or i in {"<math.h>", "<string.h>", "<stdlib.h>",
                                                "<stddef.h>", "<time.h>", "<stdio.h>"}
               for i in includes), includes  # the C standard library only


@needs_cc
def test_failed_states_give_a_status_code_and_leave_u_alone(quadrotor):
    """An infeasible state, a non-finite one: a declared code, u untouched (never NaN)."""
    cfg, mpc = _reference("quadrotor")
    c = _controller(quadrotor, mpc)
    far = 2.0 * np.asarray(cfg.simulation.x0)
    python = mpc.solve(far, check=False)
    assert not python.success
    c.reset()
    c.last_input[:] = 7.0
    code = c.raw_step(far)
    assert decode(code) is python.status  # the same SQP fails the same way
    assert decode(code) is not Status.OPTIMAL and decode(code) in set(SQP_STATUS.values())
    assert np.all(c.last_input == 7.0)
    bad = np.asarray(cfg.simulation.x0, dtype=float)
    bad[3] = math.nan
    assert c.raw_step(bad) == INVALID_STATE and np.all(c.last_input == 7.0)


@needs_cc
def test_iteration_cap_and_time_budget_have_their_status_codes(quadrotor):
    cfg, mpc = _reference("quadrotor", max_iter=2)
    c = _controller(quadrotor, mpc)
    x0 = np.asarray(cfg.simulation.x0, dtype=float)
    c.set_limits(2, 0.0)
    c.reset()
    assert c.step(x0).status is Status.MAX_ITERATIONS
    assert mpc.solve(x0, check=False).status is Status.MAX_ITERATIONS  # the same cap in Python
    assert c.raw_step(x0) == C_CODES[Status.MAX_ITERATIONS]
    c.set_limits(100, 1e-9)
    c.reset()
    assert c.step(x0).status is Status.TIME_LIMIT
    with pytest.raises(ConfigError):
        c.set_limits(-1, 0.0)
    c.set_limits(100, 0.0)
    c.reset()
    assert c.step(x0).status is Status.OPTIMAL


def test_limits_are_declared_once_and_reach_the_header(tmp_path, capsys):
    out = tmp_path / "q"
    assert main(["export", str(EXAMPLES["quadrotor"]), "--out", str(out), "--no-verify",
                 "--max-iter", "7", "--time-budget", "0.002", "--json"]) == 0
    header = (out / "hcmpc_controller.h").read_text()
    assert "#define HCMPC_MAX_ITER 7 " in header and "#define HCMPC_TIME_BUDGET 0.002 " in header
    assert json.loads(capsys.readouterr().out)["verification"] is None
    assert {"CMakeLists.txt", "hcmpc_step.c", "hcmpc_nohpipm.h", "hcmpc_kernels.c",
            "hcmpc_sqp_solver.c"} <= {p.name for p in out.iterdir()}
    assert main(["export", str(EXAMPLES["quadrotor"]), "--out", str(tmp_path / "r"),
                 "--no-verify", "--time-budget", "-1"]) == 2


def test_limits_are_refused_for_a_linear_export(tmp_path):
    from hcmpc.export import export
    from hcmpc.examples import scalar

    with pytest.raises(ConfigError, match="nonlinear export"):
        export(HCMPC(scalar.problem(5, 3)), tmp_path / "s", max_iter=3, verify_export=False)
    assert not (tmp_path / "s").exists()


def test_a_model_casadi_cannot_generate_is_refused_in_one_line(monkeypatch):
    from hcmpc.export import nonlinear
    from hcmpc.transcription import sqp_kernels

    def refuse(layout):
        raise RuntimeError("'eval_sx' not defined for Callback\nmore")

    monkeypatch.setattr(sqp_kernels, "kernel_set", refuse)
    _, mpc = _reference("pendulum")
    with pytest.raises(ConfigError, match="cannot be exported as C") as err:
        nonlinear.reference_controller(HCMPC(mpc.problem, backend="ipopt"))
    assert "\n" not in str(err.value)


@needs_cc
def test_python_api_exports_the_pendulum(tmp_path):
    from hcmpc.export import export

    cfg, _ = _reference("pendulum")
    mpc = HCMPC(cfg.problem, backend="ipopt")
    result = export(mpc, tmp_path / "p", x0=cfg.simulation.x0, steps=10)
    assert result.passed and result.verification.backend == "sqp"
    assert all(c.iteration_mismatches is not None for c in result.verification.checks
               if c.steps)
    compiled = result.load()
    assert isinstance(compiled, SQPController)
    assert compiled.step(np.asarray(cfg.simulation.x0)).status is Status.OPTIMAL
    budgeted = export(mpc, tmp_path / "b", x0=cfg.simulation.x0, steps=3, time_budget=1e-9)
    assert budgeted.passed  # verified without the budget ...
    again = budgeted.load()
    again.reset()  # ... which the loaded library has again: a cold step runs out of it
    assert again.step(np.asarray(cfg.simulation.x0)).status is Status.TIME_LIMIT
    X, U = compiled.prediction()
    assert X.shape == (mpc.problem.N + 1, 2) and U.shape == (mpc.problem.N, 1)


def test_nonlinear_status_codes_are_declared_once_for_the_deploying_page():
    from hcmpc.export.sqp_source import SQPExportData, header
    from hcmpc.solvers.sqp import STATUS

    docs = (ROOT / "docs" / "deploying.md").read_text()
    for enum, code, name, meaning in table(nonlinear=True):
        assert f"| `{enum}` | {code} | `{name}` | {meaning} |" in docs
    assert SQP_STATUS is STATUS and STATUS[4] is Status.TIME_LIMIT
    data = SQPExportData(problem="p", N=1, nx=1, nu=1, stage_nk=(0, 0), stage_kid=(),
                         row_offset=(0, 0, 0), lbx=np.zeros((2, 1)), ubx=np.zeros((2, 1)),
                         lbu=np.zeros((1, 1)), ubu=np.zeros((1, 1)), sizes=(1, 1, 1, 1),
                         opts=(1e-10, 100.0, 0, 0, 0, 1, 0, 0), time_budget=0.0, source="",
                         solver="")
    text = header(data, "*/ stamp")
    assert f"#define HCMPC_SQP_CODES {max(STATUS) + 1}" in text and "*/ stamp" not in text


@needs_cc
@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmakelists_builds_the_static_library(pendulum, tmp_path):
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(pendulum), "-B", str(build)], check=True,
                   capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    assert (build / "libhcmpc_controller.a").is_file()


@needs_cc
def test_a_schedule_controller_exports_too(tmp_path):
    """An ``MPC`` (the ``[[schedule]]`` form) of a nonlinear problem: the same SQP export."""
    from hcmpc.controller import MPC
    from hcmpc.export import export

    cfg = load_config(EXAMPLES["pendulum"])
    result = export(MPC(cfg.ocp, "ipopt"), tmp_path / "m", states=[cfg.simulation.x0], steps=5)
    assert result.passed and result.verification.checks[0].steps == 5
    assert "### Set X1 (predicted states 1 to" in (tmp_path / "m" / "README.md").read_text()
