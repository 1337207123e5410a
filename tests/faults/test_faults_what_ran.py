"""Issue 20, item 7: say what ran (the backend that solved, flags that would be ignored, statuses).

``certify --mode a-posteriori`` with ``backend = "ipopt"`` ran every solve on the
automatically chosen ``sqp`` while its JSON said ``"backend": "ipopt"``;
``--workers`` with ``--scheduler`` and ``--method`` with a posteriori were
silently ignored; IPOPT's ``Maximum_CpuTime_Exceeded`` was labelled
``max_iterations``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcmpc import HCMPC
from hcmpc.certificates import certify
from hcmpc.settings.certify import CertifyOptions
from hcmpc.exceptions import ConfigError
from hcmpc.solution import Status
from hcmpc.solvers import get_backend
from hcmpc.solvers.ipopt_ import map_status as ipopt_status
from hcmpc.solvers.osqp_ import map_status as osqp_status
from hcmpc.sweep.options import SweepOptions

MODEL = """
import casadi as ca


def f(x, u):
    return ca.vertcat(0.8 * x[0] + 0.1 * ca.sin(x[1]), 0.9 * x[1] + 0.2 * ca.sin(x[0]) + u[0])
"""

CONFIG = """
[model]
kind = "nonlinear"
f = "twostate:f"
nx = 2
nu = 1
[cost]
Q = [1.0, 1.0]
R = 1.0
[inputs]
lower = [-1.0]
upper = [1.0]
[sets.X1]
lower = [-1.0, -1.0]
upper = [1.0, 1.0]
[sets.X2]
lower = [-3.0, -3.0]
upper = [3.0, 3.0]
[horizon]
N = 4
Ntilde = 2
[simulation]
x0 = [0.6, -0.4]
steps = 8
[solver]
backend = "ipopt"
"""


@pytest.fixture
def nonlinear_config(tmp_path: Path) -> Path:
    (tmp_path / "twostate.py").write_text(MODEL)
    path = tmp_path / "twostate.toml"
    path.write_text(CONFIG)
    return path


def test_a_posteriori_json_names_the_backend_that_solved(nonlinear_config: Path, cli) -> None:
    out = nonlinear_config.parent / "report.json"
    run = cli("certify", str(nonlinear_config), "--mode", "a-posteriori", "--no-baseline",
              "--json", "--out", str(out))
    assert run.code in (0, 1), run.err
    payload = json.loads(out.read_text())
    from hcmpc.config import load_config

    mpc = load_config(nonlinear_config).run.controller()
    ran = mpc.certifying()
    assert payload["backend"] == ran.backend and payload["aux_backend"] == ran.aux_backend
    assert ran.backend in payload["solved_by"]
    if ran is not mpc:  # the automatic certificate-grade backend (sqp where it is available)
        assert payload["backend"] != "ipopt" and payload["backend_requested"] == "ipopt"
    else:
        assert "backend_requested" not in payload


def test_report_backends_a_priori() -> None:
    from hcmpc.examples import scalar

    report = certify(HCMPC(scalar.problem(5, 3), "osqp"), x0=[5.0], baseline=False)
    assert report.to_dict()["backend"] == "osqp"
    assert report.backends["aux_backend"] == "osqp" and "backend_requested" not in report.backends


def test_method_with_a_posteriori_is_refused(cli) -> None:
    with pytest.raises(ConfigError, match=r"^method: method 'exact' chooses a priori evidence"):
        CertifyOptions(mode="a-posteriori", method="exact")
    assert CertifyOptions(mode="a-posteriori").method == "auto"
    run = cli("certify", "scalar", "--mode", "a-posteriori", "--method", "global")
    assert run.code == 2
    errors = [line for line in run.err_lines if line.startswith("hcmpc: error:")]
    assert len(errors) == 1 and "a priori evidence" in errors[0]


def test_workers_with_a_scheduler_are_refused(cli) -> None:
    with pytest.raises(ConfigError, match=r"^workers: the Dask cluster's own workers"):
        SweepOptions.of(workers=4, scheduler="tcp://127.0.0.1:1")
    # refused the same way by certify and sweep, even --workers 1 (it would be ignored)
    for args in (("sweep", "scalar", "--N", "5", "--Ntilde", "3"), ("certify", "scalar")):
        for workers in ("2", "1"):
            run = cli(*args, "--workers", workers, "--scheduler", "tcp://127.0.0.1:1")
            assert run.code == 2, args
            errors = [line for line in run.err_lines if line.startswith("hcmpc: error:")]
            assert len(errors) == 1 and errors[0].startswith("hcmpc: error: --workers: "), args


def test_time_limits_are_not_iteration_limits() -> None:
    assert ipopt_status("Maximum_CpuTime_Exceeded") is Status.TIME_LIMIT
    assert ipopt_status("Maximum_WallTime_Exceeded") is Status.TIME_LIMIT
    assert ipopt_status("Maximum_Iterations_Exceeded") is Status.MAX_ITERATIONS
    assert osqp_status("run time limit reached") is Status.TIME_LIMIT
    assert osqp_status("maximum iterations reached") is Status.MAX_ITERATIONS
    for name in ("ipopt", "ipopt-compiled", "osqp"):
        table = get_backend(name).status_map
        assert all(v is Status.TIME_LIMIT for k, v in table.items() if "time" in str(k).lower())


def test_simulate_json_lists_what_solved(tmp_path: Path, cli) -> None:
    out = tmp_path / "run.json"
    run = cli("simulate", "scalar", "--backend", "osqp", "--steps", "3", "--out", str(out))
    assert run.code == 0, run.err
    payload = json.loads(out.read_text())
    assert payload["backend"] == "osqp" and payload["solved_by"] == ["osqp"]
