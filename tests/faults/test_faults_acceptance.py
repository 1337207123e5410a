"""Issue 30, items 3, 4 and 11 from the command line: what a config's ``[solver.options]`` can
no longer do.

On f9927b1: sqp ``tol = 1e300`` on the pendulum certified ``omega_implicit 0.99999`` a
posteriori (exit 0); DAQP ``dual_tol = 1.0`` certified ``omega_implicit 0.2795`` for 0.2559;
``ipopt.max_iter = 4294967298`` ran 2 iterations; DAQP ``iter_limit = 2**31`` and OSQP's
out-of-range settings were internal errors (exit 1); OSQP ``scaling = 1e9`` hung. Each is now
one error line naming the option, exit status 2, before any solve.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import assert_clean, scalar_config

PENDULUM = Path(__file__).resolve().parents[2] / "examples" / "pendulum"


def _solver(backend: str, options: str) -> str:
    return f'\n[solver]\nbackend = "{backend}"\n[solver.options]\n{options}\n'


@pytest.mark.parametrize("backend, options, field", [
    ("daqp", "dual_tol = 1.0", "solver.options.dual_tol: refused"),
    ("daqp-fast", "primal_tol = 1e300", "solver.options.primal_tol: refused"),
    ("osqp", "eps_abs = 1e300", "solver.options.eps_abs: refused"),
    ("ipopt", '"ipopt.constr_viol_tol" = 1e300', "solver.options.ipopt.constr_viol_tol: refused"),
    ("ipopt", '"ipopt.max_iter" = 4294967298', "solver.options.ipopt.max_iter: expected an "
                                               "integer <= 2147483647"),
    ("daqp", "iter_limit = 2147483648", "solver.options.iter_limit: expected an integer"),
    ("osqp", "scaling = 1000000000", "solver.options.scaling: expected an integer <= 100"),
    ("osqp", "alpha = 5.0", "solver.options.alpha: expected a number"),
    ("osqp", "adaptive_rho_tolerance = 0.5", "solver.options.adaptive_rho_tolerance: expected"),
])
def test_certify_refuses_the_option(backend: str, options: str, field: str, cli,
                                    tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path, _solver(backend, options))
    run = cli("certify", str(cfg))
    assert_clean(run, [2])
    (line,) = run.err_lines
    assert line.startswith(f"hcmpc: error: {field}"), line


def test_a_loose_sqp_tolerance_certifies_nothing_on_the_pendulum(cli, tmp_path: Path) -> None:
    cfg = tmp_path / "pendulum.toml"
    cfg.write_text((PENDULUM / "pendulum.toml").read_text() + _solver("sqp", "tol = 1e300"))
    (tmp_path / "pendulum_model.py").write_text((PENDULUM / "pendulum_model.py").read_text())
    run = cli("certify", str(cfg), "--mode", "a-posteriori")
    assert_clean(run, [2])
    assert run.err_lines[-1].startswith("hcmpc: error: solver.options.tol: refused: 1e+300")
    assert "certified" not in run.out
