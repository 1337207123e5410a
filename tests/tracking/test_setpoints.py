"""Setpoints: ``[target] x`` runs the controller, the closed loop and the certificates in
shifted coordinates ``x - x_s``, ``u - u_s`` (:mod:`hcmpc.tracking`)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc import HCMPC
from hcmpc.cli.main import main
from hcmpc.config import load_config, parse_config
from hcmpc.exceptions import ConfigError
from hcmpc.models import LinearDynamics, NonlinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box
from hcmpc.settings import SimulationSettings
from hcmpc.tracking import simulate_tracking, steady_state, track

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"
TARGET = [0.5, 0.0]


def msd_data(**tables: Any) -> dict[str, Any]:
    data = tomllib.loads(MSD.read_text())
    data.update(tables)
    return data


def write(tmp_path: Path, data: dict[str, Any], name: str = "c.toml") -> Path:
    """``data`` as a TOML file (numbers written in full: ``repr``)."""
    def value(v: Any) -> str:
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple, np.ndarray)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else repr(v)

    lines: list[str] = []

    def table(prefix: str, t: dict[str, Any]) -> None:
        lines.append(f"[{prefix}]")
        subs = {k: v for k, v in t.items() if isinstance(v, dict)}
        lines.extend(f"{k} = {value(v)}" for k, v in t.items() if k not in subs)
        for k, v in subs.items():
            table(f"{prefix}.{k}", v)

    for key, t in data.items():
        if not isinstance(t, dict):
            lines.insert(0, f"{key} = {value(t)}")
    for key, t in data.items():
        if isinstance(t, dict):
            table(key, t)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any]]:
    code = main([*argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_simulate_converges_to_the_target(tmp_path: Path, capsys: Any) -> None:
    path = write(tmp_path, msd_data(target={"x": TARGET}))
    code, out = run_json(capsys, "simulate", str(path))
    assert code == 0 and out["status"] == "completed"
    states = np.asarray(out["states"])
    assert np.allclose(states[0], [0.9, -0.5])  # true coordinates
    error = float(np.linalg.norm(states[-1] - TARGET))
    assert error <= out["tol"] and out["converged_step"] is not None
    assert np.allclose(out["inputs"][-1], [1.0], atol=1e-5)  # the steady input k x_s = 1
    assert out["coordinates"]["system"] == "shifted"
    assert np.allclose(out["coordinates"]["u_s"], [1.0])


def hand_shifted(tmp_path: Path) -> Path:
    """The same problem written by hand about x_s = (0.5, 0), u_s = 1 = k x_s."""
    data = msd_data()
    xs, us = np.array(TARGET), np.array([1.0])
    X1 = data["sets"]["X1"]
    H = np.array(X1["H"])
    data["sets"]["X1"] = {"H": X1["H"], "h": list(np.array(X1["h"]) - H @ xs)}
    X2 = data["sets"]["X2"]
    data["sets"]["X2"] = {"lower": list(np.array(X2["lower"]) - xs),
                          "upper": list(np.array(X2["upper"]) - xs)}
    data["inputs"] = {"lower": list(np.array(data["inputs"]["lower"]) - us),
                      "upper": list(np.array(data["inputs"]["upper"]) - us)}
    data["simulation"]["x0"] = list(np.array(data["simulation"]["x0"]) - xs)
    return write(tmp_path, data, "hand.toml")


def test_a_priori_certificate_is_the_hand_shifted_problems(tmp_path: Path, capsys: Any) -> None:
    path = write(tmp_path, msd_data(target={"x": TARGET}))
    code, tracked = run_json(capsys, "certify", str(path))
    code_hand, hand = run_json(capsys, "certify", str(hand_shifted(tmp_path)))
    assert code == code_hand == 0
    assert tracked["mode"] == "a-priori" and tracked["method"] == hand["method"] == "global"
    assert tracked["coordinates"]["system"] == "shifted"
    assert "shifted coordinates x - x_s" in tracked["coordinates"]["statement"]
    assert hand["coordinates"]["system"] == "model"
    assert np.allclose(tracked["x0"], hand["x0"])
    assert tracked["certificates"].keys() == hand["certificates"].keys()
    for name, cert in tracked["certificates"].items():
        other = hand["certificates"][name]
        assert cert["status"] == other["status"], name
        if cert["value"] is not None:
            assert cert["value"] == pytest.approx(other["value"], rel=1e-6, abs=1e-9), name
    assert tracked["bounds"]["value"] == pytest.approx(hand["bounds"]["value"], rel=1e-9)
    assert tracked["bounds"]["closed_loop_cost"] == pytest.approx(
        hand["bounds"]["closed_loop_cost"], rel=1e-6)


def test_certify_text_names_the_coordinates(tmp_path: Path, capsys: Any) -> None:
    path = write(tmp_path, msd_data(target={"x": TARGET}))
    assert main(["certify", str(path), "--method", "estimate", "--samples", "8"]) == 0
    assert "coordinates: shifted coordinates x - x_s, u - u_s" in capsys.readouterr().out
    assert main(["certify", str(MSD), "--method", "estimate", "--samples", "8"]) == 0
    assert "coordinates: model coordinates (x, u)" in capsys.readouterr().out


@pytest.mark.parametrize(("target", "field", "match"), [
    ({"x": [0.5]}, "target.x", "expected 2 entries"),
    ({"x": [0.5, 0.0, 1.0]}, "target.x", "expected 2 entries"),
    ({"x": [0.5, 0.3]}, "target.x", "not reachable as an equilibrium"),
    ({"x": [1.2, 0.0]}, "target.x", "outside X1"),
    ({"x": [1.0, 0.0]}, "target.x", "on the boundary of X1"),
    ({"x": [0.5, 0.0], "u": [0.2]}, "target.u", "not an equilibrium"),
    ({"x": [0.5, 0.0], "u": [1.0, 0.0]}, "target.u", "expected 1 entries"),
    ({"u": [1.0]}, "target.x", "needs its target state"),
    ({"x": [0.5, "a"]}, "target.x[1]", "number"),
    ({"y": [0.5, 0.0]}, "target.y", "unknown key"),
])
def test_bad_targets_name_the_field(target: dict[str, Any], field: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        parse_config(msd_data(target=target))
    assert err.value.field == field


def test_steady_input_outside_U_names_target_u() -> None:
    data = msd_data(target={"x": [0.9, 0.0]})  # u_s = 1.8: inside U = [-2, 2]
    assert parse_config(data).problem.coordinates is not None
    data["inputs"] = {"lower": [-2.0], "upper": [1.5]}
    with pytest.raises(ConfigError, match="lies outside U") as err:
        parse_config(data)
    assert err.value.field == "target.u"


def test_python_track_matches_the_config_and_maps_in_and_out() -> None:
    cfg = parse_config(msd_data(target={"x": TARGET}))
    base = load_config(MSD).problem
    problem = track(base, TARGET)
    assert problem.coordinates is not None
    assert np.allclose(problem.coordinates.u_s, cfg.problem.coordinates.u_s)
    assert np.allclose(problem.X1.h, cfg.problem.X1.h)
    assert np.allclose(cfg.simulation.x0, [0.4, -0.5])  # x0 in the problem's coordinates
    res = simulate_tracking(HCMPC(problem), [0.9, -0.5], 300)
    assert res.success and np.linalg.norm(res.states[-1] - TARGET) <= res.tol
    assert problem.with_horizons(8, 3).coordinates is problem.coordinates
    with pytest.raises(ConfigError, match="already written in other coordinates"):
        track(problem, TARGET)


def test_target_enters_the_problem_hash_and_the_origin_is_the_plain_problem() -> None:
    plain = parse_config(msd_data())
    at_origin = parse_config(msd_data(target={"x": [0.0, 0.0]}))
    moved = parse_config(msd_data(target={"x": TARGET}))
    assert moved.run.key != plain.run.key
    assert at_origin.problem.coordinates is not None and not at_origin.problem.coordinates.shifted
    a = plain.run.controller().solve(np.array([0.9, -0.5]))
    b = at_origin.run.controller().solve(np.array([0.9, -0.5]))
    assert np.allclose(a.inputs, b.inputs, atol=1e-10)


def test_schedule_configs_refuse_a_target() -> None:
    data = tomllib.loads((ROOT / "examples" / "scalar_schedule.toml").read_text())
    data["target"] = {"x": [0.5]}
    with pytest.raises(ConfigError, match="K-segment") as err:
        parse_config(data)
    assert err.value.field == "target"


def test_nonlinear_steady_state_by_root_solve() -> None:
    import casadi as ca

    # a damped pendulum x+ = x + 0.1 (v, -sin(p) - v + u): held at p = 0.3 by u = sin(0.3)
    dyn = NonlinearDynamics(lambda x, u: ca.vertcat(
        x[0] + 0.1 * x[1], x[1] + 0.1 * (-ca.sin(x[0]) - x[1] + u[0])), 2, 1)
    U, X1 = Box([-1.0], [1.0]), Box([-1.0, -1.0], [1.0, 1.0])
    steady = steady_state(dyn, U, X1, [0.3, 0.0])
    assert steady.how == "root solve" and steady.residual < 1e-12
    assert steady.u == pytest.approx([np.sin(0.3)], abs=1e-10)
    with pytest.raises(ConfigError, match="not reachable") as err:
        steady_state(dyn, U, X1, [0.3, 0.2])
    assert err.value.field == "target.x"
    problem = track(HCMPCProblem(dyn, QuadraticCost(np.diag([10.0, 1.0]), 0.1 * np.eye(1)), U, X1,
                                 Box([-2.0, -2.0], [2.0, 2.0]), 6, 3), [0.3, 0.0])
    assert np.allclose(problem.dynamics.step(np.zeros(2), np.zeros(1)), 0.0, atol=1e-12)
    res = simulate_tracking(HCMPC(problem), [0.0, 0.0], 300, tol=1e-5)
    assert res.success and np.linalg.norm(res.states[-1] - [0.3, 0.0]) <= 1e-5


def test_linear_least_norm_input_when_not_unique() -> None:
    dyn = LinearDynamics([[1.0]], [[1.0, 1.0]])  # an integrator: x_s holds with u1 + u2 = 0
    steady = steady_state(dyn, Box([-1.0, -1.0], [1.0, 1.0]), Box([-2.0], [2.0]), [0.7])
    assert steady.how == "least squares" and np.allclose(steady.u, [0.0, 0.0])


def test_simulation_x0_default_is_unchanged_without_a_target() -> None:
    assert parse_config(msd_data()).problem.coordinates is None
    assert SimulationSettings().x0 is None


def test_invariant_X1_is_translated_and_stays_invariant() -> None:
    """A translation commutes with the pre-set recursion: the invariant X1 of the model,
    shifted by x_s, is control invariant for the shifted problem (Assumption 2)."""
    from hcmpc.checks import check_control_invariance
    from hcmpc.config._loader import builtin_configs

    data = tomllib.loads(builtin_configs()["double_integrator_invariant"].read_text())
    plain = parse_config(data)
    data["target"] = {"x": [0.4, 0.0]}  # u_s = 0: a position the double integrator holds
    moved = parse_config(data)
    assert np.allclose(moved.problem.coordinates.u_s, [0.0])
    X1, Y1 = plain.problem.X1, moved.problem.X1
    assert np.allclose(Y1.H, X1.H) and np.allclose(Y1.h, X1.h - X1.H @ [0.4, 0.0])
    assert check_control_invariance(moved.problem).invariant is True
    res = moved.run.controller().solve(moved.simulation.x0)
    assert res.success and np.allclose(moved.simulation.x0, [-1.2, 0.5])


def test_the_c_export_refuses_a_shifted_problem(tmp_path: Path) -> None:
    from hcmpc.export import export

    problem = track(load_config(MSD).problem, TARGET)
    with pytest.raises(ConfigError, match="the C export takes the model's own state") as err:
        export(HCMPC(problem), tmp_path / "out", verify_export=False)
    assert err.value.field == "target" and not (tmp_path / "out").exists()


def test_soft_sets_stay_soft_about_the_target() -> None:
    data = msd_data(target={"x": TARGET})
    data["sets"]["X1"]["soft"] = True
    cfg = parse_config(data)
    assert cfg.problem.soft_X1.soft and not cfg.problem.soft_X2.soft
    assert cfg.problem.coordinates is not None
    sol = cfg.run.controller().solve(cfg.simulation.x0)
    assert sol.success


def test_a_plant_is_written_in_the_shifted_coordinates_too() -> None:
    """[plant] equal to [model] gives the nominal loop (the plant is shifted with the problem);
    another plant, or a seeded disturbance, gives another loop, in true coordinates."""
    from hcmpc.cli._simulate import run_closed_loop

    model = msd_data()["model"]
    nominal = parse_config(msd_data(target={"x": TARGET}))
    same = parse_config(msd_data(target={"x": TARGET}, plant=dict(model)))
    heavier = dict(model, A=[[0.99, 0.0977], [-0.21, 0.95]])
    other = parse_config(msd_data(target={"x": TARGET}, plant=heavier))
    pushed = parse_config(msd_data(target={"x": TARGET}, disturbance={
        "kind": "uniform", "lower": [-0.002, -0.002], "upper": [0.002, 0.002], "seed": 3}))
    a, b, c, d = (run_closed_loop(cfg, cfg.run.controller())
                  for cfg in (nominal, same, other, pushed))
    assert np.allclose(a.states, b.states, atol=1e-12) and np.allclose(a.inputs, b.inputs)
    assert np.allclose(c.states[0], [0.9, -0.5]) and not np.allclose(c.states[:50], a.states[:50])
    assert np.linalg.norm(c.states[-1] - TARGET) < 0.1  # near the target: no integral action
    assert d.disturbances.shape == (d.steps, 2) and np.all(np.abs(d.disturbances) <= 0.002)
    assert np.allclose(d.states[0], [0.9, -0.5]) and np.linalg.norm(d.states[-1] - TARGET) < 0.05


def test_an_input_rate_with_a_disturbance_is_refused() -> None:
    data = msd_data(target={"x": TARGET}, disturbance={"kind": "gaussian", "std": [0.01, 0.01]})
    data["cost"]["S"] = [1.0]
    with pytest.raises(ConfigError, match="not supported yet") as err:
        parse_config(data)
    assert err.value.field == "cost.S"
