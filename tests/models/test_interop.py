"""python-control interop, sample times, time axes, DataFrames and 1x1 TOML scalars."""

from __future__ import annotations

import builtins
import sys

import numpy as np
import pytest

from hcmpc import (
    HCMPC,
    Box,
    ContinuousDynamics,
    HCMPCProblem,
    LinearDynamics,
    NonlinearDynamics,
    QuadraticCost,
    simulate,
)
from hcmpc.certificates import certify
from hcmpc.config import parse_config
from hcmpc.exceptions import ConfigError, HCMPCError

control = pytest.importorskip("control")

A = [[0.9, 0.1], [0.0, 0.9]]
B = [[0.0], [0.1]]


def _problem(dynamics) -> HCMPCProblem:
    return HCMPCProblem(dynamics=dynamics, cost=QuadraticCost(Q=np.eye(2), R=1.0),
                        inputs=Box([-1.0], [1.0]), X1=Box([-1.0, -1.0], [1.0, 1.0]),
                        X2=Box([-3.0, -3.0], [3.0, 3.0]), N=6, Ntilde=3)


def test_discrete_statespace_builds_simulates_and_certifies() -> None:
    sys_d = control.ss(A, B, np.eye(2), np.zeros((2, 1)), 0.1)
    problem = _problem(sys_d)
    assert isinstance(problem.dynamics, LinearDynamics) and problem.dynamics.dt == 0.1
    mpc = HCMPC(problem)
    run = simulate(mpc, [0.5, 0.2], 60)
    np.testing.assert_allclose(run.times[:3], [0.0, 0.1, 0.2])
    assert run.time_unit == "s" and run.dt == 0.1
    report = certify(mpc, x0=[0.5, 0.2])
    assert report["alpha_rdp"].status == "certified"
    ref = simulate(HCMPC(_problem(LinearDynamics(A, B))), [0.5, 0.2], 60)
    np.testing.assert_allclose(run.states, ref.states)
    assert ref.dt is None and ref.time_unit == "step"
    np.testing.assert_array_equal(ref.times, np.arange(ref.states.shape[0]))


def test_statespace_conversions() -> None:
    sys_d = control.ss(A, B, np.eye(2), np.zeros((2, 1)), 0.1)
    assert LinearDynamics.from_statespace(sys_d).dt == 0.1
    assert LinearDynamics(sys_d).dt == 0.1
    assert LinearDynamics.from_statespace(control.ss(A, B, np.eye(2), np.zeros((2, 1)),
                                                     True)).dt is None
    sys_c = control.ss([[0.0, 1.0], [-2.0, -0.4]], [[0.0], [1.0]], np.eye(2), np.zeros((2, 1)))
    zoh = LinearDynamics.from_statespace(sys_c, dt=0.1, method="zoh")
    np.testing.assert_allclose(zoh.A, sys_c.sample(0.1, "zoh").A)
    assert zoh.dt == 0.1


@pytest.mark.parametrize("call, field, match", [
    (lambda s: LinearDynamics.from_statespace(s), "dt", "needs a sample time"),
    (lambda s: LinearDynamics.from_statespace(s, dt=0.1), "method", "discretisation method"),
    (lambda s: LinearDynamics.from_statespace(s, dt=0.1, method="rk4"), "method", "one of"),
    (lambda s: LinearDynamics.from_statespace(s, dt=-1.0, method="zoh"), "dt", "> 0"),
    (lambda s: LinearDynamics(s), "A", "from_statespace"),
    (lambda s: _problem(s), "dynamics", "explicit discretisation"),
    (lambda s: LinearDynamics.from_statespace("not a system"), "sys", "control.StateSpace"),
])
def test_continuous_statespace_needs_explicit_discretisation(call, field, match) -> None:
    sys_c = control.ss([[0.0, 1.0], [-2.0, -0.4]], [[0.0], [1.0]], np.eye(2), np.zeros((2, 1)))
    with pytest.raises(ConfigError, match=match) as info:
        call(sys_c)
    assert info.value.field == field


def test_discrete_statespace_with_other_dt_is_refused() -> None:
    sys_d = control.ss(A, B, np.eye(2), np.zeros((2, 1)), 0.1)
    with pytest.raises(ConfigError, match="sample time is 0.1") as info:
        LinearDynamics.from_statespace(sys_d, dt=0.2)
    assert info.value.field == "dt"


def test_every_dynamics_keeps_its_sample_time() -> None:
    f = lambda x, u: x + u
    assert NonlinearDynamics(f, 1, 1, dt=0.5).dt == 0.5
    assert NonlinearDynamics(f, 1, 1).dt is None
    assert ContinuousDynamics(f, 1, 1, 0.2).dt == 0.2
    with pytest.raises(ConfigError, match="^dt: "):
        NonlinearDynamics(f, 1, 1, dt=0.0)


def test_to_dataframe() -> None:
    pd = pytest.importorskip("pandas")
    run = simulate(HCMPC(_problem(LinearDynamics(A, B, dt=0.1))), [0.5, 0.2], 30)
    frame = run.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and len(frame) == run.steps + 1
    assert list(frame.columns[:5]) == ["step", "time", "x[0]", "x[1]", "u[0]"]
    np.testing.assert_allclose(frame["x[1]"], run.states[:, 1])
    np.testing.assert_allclose(frame["u[0]"][:-1], run.inputs[:, 0])
    assert np.isnan(frame["u[0]"].iloc[-1]) and frame["time"].iloc[1] == pytest.approx(0.1)


def test_to_dataframe_without_pandas_says_how_to_install(monkeypatch) -> None:
    run = simulate(HCMPC(_problem(LinearDynamics(A, B))), [0.5, 0.2], 5)
    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ModuleNotFoundError("No module named 'pandas'", name="pandas")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "pandas", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(HCMPCError, match="pip install pandas"):
        run.to_dataframe()


SCALAR = {"model": {"kind": "linear", "A": 1.5, "B": 1.0, "dt": 0.5},
          "cost": {"Q": 1.0, "R": 16.0}, "inputs": {"lower": [-5.0], "upper": [5.0]},
          "sets": {"X1": {"lower": [-5.0], "upper": [5.0]},
                   "X2": {"lower": [-15.0], "upper": [15.0]}},
          "horizon": {"N": 5, "Ntilde": 3}, "simulation": {"x0": [5.0]}}


def test_toml_scalars_are_1x1_matrices_as_in_python() -> None:
    cfg = parse_config(SCALAR)
    assert cfg.problem.cost.R.tolist() == [[16.0]] and cfg.problem.dynamics.A.tolist() == [[1.5]]
    assert cfg.problem.dynamics.dt == 0.5
    python = QuadraticCost(Q=1.0, R=16.0)
    assert python.R.tolist() == cfg.problem.cost.R.tolist()
    assert LinearDynamics(A=1.5, B=1.0).B.tolist() == [[1.0]]


def test_errors_name_python_arguments_toml_fields_and_flags(capsys) -> None:
    from hcmpc.cli.main import main

    with pytest.raises(ConfigError) as py:
        QuadraticCost(Q=[[-1.0]], R=1.0)
    assert py.value.field == "Q"
    bad = {**SCALAR, "cost": {"Q": -1.0, "R": 16.0}}
    with pytest.raises(ConfigError) as toml:
        parse_config(bad)
    assert toml.value.field == "cost.Q"
    with pytest.raises(ConfigError) as horizon:
        parse_config({**SCALAR, "horizon": {"N": 5, "Ntilde": 6}})
    assert horizon.value.field == "horizon.Ntilde"
    with pytest.raises(ConfigError) as problem:
        _problem(LinearDynamics(A, B)).with_horizons(5, 6)
    assert problem.value.field == "Ntilde"
    assert main(["certify", "scalar", "--x0", "40"]) == 2
    assert "hcmpc: error: --x0: x0 = [40.0] lies outside X1" in capsys.readouterr().err
    assert main(["simulate", "scalar", "--Ntilde", "9"]) == 2
    assert "hcmpc: error: --Ntilde: Ntilde = 9 exceeds N = 5" in capsys.readouterr().err
    assert main(["certify", "quadrotor", "--mode", "a-posteriori", "--aux-backend", "daqp"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hcmpc: error: --aux-backend: backend 'daqp' cannot solve") and \
        "HC(" not in err and "ipopt" in err
