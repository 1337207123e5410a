"""The exported least-distance data reproduce the condensed QP's solution, input and value."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC
from hcmpc.examples import double_integrator, scalar
from hcmpc.exceptions import ConfigError
from hcmpc.export.data import export_data, exportable_qp


def _z_of(mpc: HCMPC, x: np.ndarray) -> tuple[np.ndarray, object]:
    """The Python solution at ``x`` mapped to ``z = R v + R^-T F x``."""
    qp = exportable_qp(mpc)
    sol = mpc.solve(x)
    # v from the predicted inputs: u_j = Psi_j x + Theta_j v (Theta stacks to an invertible map)
    Theta = qp.Theta.reshape(-1, qp.n_var)
    v = np.linalg.solve(Theta, sol.inputs.reshape(-1) - (qp.Psi @ x).reshape(-1))
    R = np.linalg.cholesky(qp.H).T
    z = R @ v + np.linalg.solve(R.T, qp.F @ x)
    return z, sol


@pytest.mark.parametrize("make, x", [
    (lambda: scalar.problem(5, 3), [5.0]),
    (lambda: scalar.problem(40, 10), [4.0]),  # pre-stabilised condensing
    (lambda: double_integrator.problem(20, 10), [-0.8, 0.6, -0.45, 0.65]),
])
def test_affine_maps_give_the_python_input_and_value(make, x):
    mpc = HCMPC(make())
    data = export_data(mpc)
    x = np.asarray(x)
    z, sol = _z_of(mpc, x)
    assert np.allclose(data.Kx @ x + data.Kz @ z, sol.first_input, atol=1e-10)
    assert 0.5 * z @ z + x @ data.Vx @ x == pytest.approx(sol.value, rel=1e-10)
    assert np.all(data.M @ z <= data.d0 + data.Dx @ x + 1e-9)
    assert np.allclose(np.linalg.norm(data.M, axis=1), 1.0)


def test_prestabilised_flag_follows_the_condensing():
    assert not export_data(HCMPC(scalar.problem(5, 3))).prestabilised
    assert export_data(HCMPC(scalar.problem(40, 10))).prestabilised


def test_nonlinear_model_is_refused_with_the_field():
    from hcmpc.config import load_config

    root = Path(__file__).resolve().parents[2]
    mpc = load_config(root / "examples/pendulum/pendulum.toml").run.controller()
    with pytest.raises(ConfigError, match="linear-quadratic problems only") as info:
        export_data(mpc)
    assert info.value.field == "model"
