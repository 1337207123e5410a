"""A closed loop on a plant that is not the model: disturbances, measurement noise, mismatch.

The must-show items of issue 27 (item 2): a seeded uniform disturbance gives the same run
twice and is recorded with the true-state violations; a mismatched ``[plant]`` gives another
run than the nominal one; a disturbance that makes a solve infeasible stops the loop cleanly
with every record kept.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from hcmpc import simulate
from hcmpc.cli.main import main
from hcmpc.config import load_config
from hcmpc.exceptions import ConfigError
from hcmpc.models import LinearDynamics
from hcmpc.plant import PlantSetup
from hcmpc.settings import DisturbanceSettings, MeasurementSettings

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "examples" / "mass_spring_damper.toml"
BOX = {"lower": [-0.01, -0.02], "upper": [0.01, 0.02], "seed": 7}


def msd_matrices(k: float, m: float = 1.0, c: float = 0.4, dt: float = 0.1) -> tuple:
    """The zero-order-hold mass-spring-damper of the example, with spring constant ``k``."""
    Ac = np.array([[0.0, 1.0], [-k / m, -c / m]])
    Bc = np.array([[0.0], [1.0 / m]])
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * dt)
    return M[:2, :2], M[:2, 2:]


def with_tables(tmp_path: Path, text: str, base: Path = MSD) -> Path:
    path = tmp_path / "loop.toml"
    path.write_text(base.read_text() + "\n" + text)
    return path


@pytest.fixture(scope="module")
def msd():
    cfg = load_config(MSD)
    return cfg, cfg.run.controller()


def test_the_example_matrices_are_the_configs() -> None:
    A, B = msd_matrices(2.0)
    model = load_config(MSD).ocp.dynamics
    assert np.allclose(A, model.A, atol=1e-12) and np.allclose(B, model.B, atol=1e-12)


def test_a_seeded_uniform_disturbance_gives_the_same_run_twice_and_is_recorded(msd) -> None:
    cfg, mpc = msd
    runs = [simulate(mpc, cfg.simulation.x0, 60, disturbance=BOX) for _ in range(2)]
    a, b = runs
    assert np.array_equal(a.states, b.states) and np.array_equal(a.inputs, b.inputs)
    assert np.array_equal(a.disturbances, b.disturbances)
    w = a.disturbances
    assert w.shape == (a.steps, 2) and np.all(w >= BOX["lower"]) and np.all(w <= BOX["upper"])
    assert np.ptp(w, axis=0).min() > 0  # drawn, not a constant
    # the true states are the model's plus the recorded disturbance
    model = cfg.ocp.dynamics
    for k in range(a.steps):
        assert np.allclose(a.states[k + 1], model.step(a.states[k], a.inputs[k]) + w[k])
    other = simulate(mpc, cfg.simulation.x0, 60, disturbance={**BOX, "seed": 8})
    assert not np.allclose(other.states, a.states)
    nominal = simulate(mpc, cfg.simulation.x0, 60, stop_at_convergence=False)
    assert nominal.conditions == "nominal" and not np.any(nominal.disturbances)
    assert a.conditions.startswith("disturbance: uniform")
    assert np.array_equal(a.measured_states, a.states)  # exact measurement


def test_the_violations_of_the_true_states_are_recorded_and_a_stop_keeps_everything(msd) -> None:
    cfg, mpc = msd
    push = {"lower": [0.0, 0.0], "upper": [0.1, 0.1], "seed": 1}
    run = simulate(mpc, [0.9, 0.5], 40, disturbance=push)
    problem = cfg.problem
    assert run.status == "infeasible" and run.failed_step == run.steps > 0
    assert "not the model's (disturbance: uniform" in run.message
    assert run.states.shape == (run.steps + 1, 2) and run.disturbances.shape == (run.steps, 2)
    assert run.measured_states.shape == run.states.shape
    X1 = [problem.X1.violation(x) for x in run.states[1:]]
    X2 = [problem.X2.violation(x) for x in run.states[1:]]
    U = [problem.inputs.violation(u) for u in run.inputs]
    assert np.allclose(run.violation_X1, X1) and np.allclose(run.violation_X2, X2)
    assert np.allclose(run.violation_U, U)
    assert run.violation_max()["X1"] == max(X1) > 0.01  # the disturbance pushed it out of X1
    assert np.array_equal(run.failed_state, run.states[-1])


def test_a_mismatched_plant_gives_another_run(msd, tmp_path: Path) -> None:
    cfg, mpc = msd
    A, B = msd_matrices(3.0)
    path = with_tables(tmp_path, f"[plant]\nkind = \"linear\"\nA = {A.tolist()}\n"
                                 f"B = {B.tolist()}\ndt = 0.1\n")
    mismatched = load_config(path)
    assert isinstance(mismatched.plant, LinearDynamics)
    assert np.allclose(mismatched.plant.A, A)
    nominal = simulate(mpc, cfg.simulation.x0, 80)
    other = simulate(mpc, cfg.simulation.x0, 80, **mismatched.loop())
    assert other.success and other.conditions.startswith("plant: LinearDynamics")
    n = min(nominal.steps, other.steps)
    assert np.abs(other.states[1:n] - nominal.states[1:n]).max() > 1e-3
    assert np.allclose(other.states[1], A @ other.states[0] + B @ other.inputs[0])
    assert other.closed_loop_cost != pytest.approx(nominal.closed_loop_cost, rel=1e-6)


def test_measurement_noise_moves_the_controller_not_the_plant(msd) -> None:
    cfg, mpc = msd
    noise = MeasurementSettings(std=(0.01, 0.01), seed=3)
    run = simulate(mpc, cfg.simulation.x0, 30, measurement=noise, stop_at_convergence=False)
    again = simulate(mpc, cfg.simulation.x0, 30, measurement=noise, stop_at_convergence=False)
    assert np.array_equal(run.states, again.states)
    v = run.measured_states - run.states
    assert v.shape == (31, 2) and 0.002 < np.std(v) < 0.05
    model, problem = cfg.ocp.dynamics, cfg.problem
    for k in range(run.steps):  # the controller acted on y_k, the plant moved from x_k
        assert np.allclose(run.inputs[k], mpc.solve(run.measured_states[k]).first_input,
                           atol=1e-7)
        assert np.allclose(run.states[k + 1], model.step(run.states[k], run.inputs[k]))
        assert run.stage_costs[k] == pytest.approx(problem.cost(run.states[k], run.inputs[k]))
    # a disturbance and noise of the same seed are independent streams
    both = simulate(mpc, cfg.simulation.x0, 5, disturbance={"std": [0.01, 0.01], "seed": 3},
                    measurement=noise)
    assert not np.allclose(both.disturbances[:5], v[1:6])


@pytest.mark.parametrize(("kwargs", "field", "match"), [
    ({"disturbance": {"lower": [0.1, 0.0], "upper": [0.0, 0.1]}}, "lower[0]", "> upper"),
    ({"disturbance": {"lower": [-0.1], "upper": [0.1]}}, "disturbance.lower", "expected 2"),
    ({"disturbance": {"lower": [-0.1, -0.1]}}, "disturbance.upper", "missing"),
    ({"disturbance": {"kind": "gaussian"}}, "disturbance.std", "missing"),
    ({"disturbance": {"std": [0.1, -0.1]}}, "std[1]", ">= 0"),
    ({"disturbance": {"kind": "gaussian", "lower": [0, 0]}}, "lower", "takes std"),
    ({"measurement": {"std": [0.1, 0.1, 0.1]}}, "measurement.std", "expected 2"),
    ({"measurement": {"sd": [0.1]}}, "measurement.sd", "unknown key"),
    ({"plant": LinearDynamics(np.eye(3), np.ones((3, 1)))}, "plant", r"\(nx, nu\) = \(3, 1\)"),
    ({"plant": "model"}, "plant", "Dynamics"),
])
def test_bad_arguments_are_refused_before_the_loop(msd, kwargs, field, match) -> None:
    cfg, mpc = msd
    with pytest.raises(ConfigError, match=match) as err:
        simulate(mpc, cfg.simulation.x0, 5, **kwargs)
    assert err.value.field.endswith(field), err.value.field


@pytest.mark.parametrize(("table", "field", "match"), [
    ('[disturbance]\nlower = [0.1, 0.0]\nupper = [0.0, 0.1]\n', "disturbance.lower[0]",
     "> upper"),
    ('[disturbance]\nkind = "uniform"\nlower = [-0.1, 0.0, 1.0]\nupper = [0.1, 0.1, 2.0]\n',
     "disturbance.lower", "expected 2 entries"),
    ('[disturbance]\nkind = "uniform"\nlower = [-0.1, 0.0]\n', "disturbance.upper", "missing"),
    ('[disturbance]\nlower = [-0.1, -inf]\nupper = [0.1, 0.1]\n', "disturbance.lower[1]",
     "finite"),
    ('[disturbance]\nkind = "gaussian"\nstd = [-0.1, 0.1]\n', "disturbance.std[0]", ">= 0"),
    ('[disturbance]\nkind = "normal"\nstd = [0.1, 0.1]\n', "disturbance.kind", "uniform"),
    ('[disturbance]\nseed = -1\n', "disturbance.seed", ">= 0"),
    ('[measurement]\nstd = [0.1]\n', "measurement.std", "expected 2 entries"),
    ('[measurement]\nstd = [0.1, -1.0]\n', "measurement.std[1]", ">= 0"),
    ('[plant]\nkind = "linear"\nA = [[1.0]]\nB = [[1.0]]\n', "plant.A", "nx = 1"),
    ('[plant]\nkind = "linear"\nA = [[1.0, 0.0], [0.0, 1.0]]\nB = [[1.0, 0.0], [0.0, 1.0]]\n',
     "plant.B", "nu = 2"),
    ('[plant]\nkind = "linear"\nA = [[1.0, 0.0], [0.0, 1.0]]\nB = [[1.0], [1.0]]\ndt = -1\n',
     "plant.dt", "> 0"),
    ('[plant]\nkind = "lineer"\n', "plant.kind", "did you mean"),
    ('[plant]\nkind = "scalar"\n', "plant.kind", "nx = 1"),
])
def test_bad_tables_name_the_field(tmp_path: Path, table: str, field: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        load_config(with_tables(tmp_path, table))
    assert err.value.field == field


def test_the_tables_read_back_from_toml_flags_and_keywords(tmp_path: Path) -> None:
    text = ('[disturbance]\nkind = "uniform"\nlower = [-0.5, -0.25]\nupper = [0.5, 0.75]\n'
            'seed = 11\n[measurement]\nstd = [0.125, 0.0]\nseed = 4\n')
    cfg = load_config(with_tables(tmp_path, text))
    want_d = DisturbanceSettings(kind="uniform", lower=(-0.5, -0.25), upper=(0.5, 0.75), seed=11)
    want_m = MeasurementSettings(std=(0.125, 0.0), seed=4)
    assert cfg.run.disturbance == want_d and cfg.run.measurement == want_m
    flags = {"disturbance": {"kind": "uniform", "lower": [-0.5, -0.25], "upper": [0.5, 0.75],
                             "seed": 11}, "measurement": {"std": [0.125, 0.0], "seed": 4}}
    by_override = load_config(MSD, flags)
    assert by_override.run.disturbance == want_d and by_override.run.measurement == want_m
    assert by_override.run.sources["disturbance.seed"] == "override"
    assert cfg.run.sources["measurement.std"] == "file"
    assert by_override.run.key == cfg.run.key != load_config(MSD).run.key
    gaussian = load_config(with_tables(tmp_path, "[disturbance]\nstd = [0.1, 0.2]\n"))
    assert gaussian.run.disturbance.distribution == "gaussian"
    assert load_config(MSD).run.disturbance.distribution is None


def test_the_cli_takes_the_flags_and_writes_the_records(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run.json"
    argv = ["simulate", str(MSD), "--steps", "25", "--disturbance-lower=-0.01,-0.02",
            "--disturbance-upper", "0.01,0.02", "--disturbance-seed", "7",
            "--measurement-std", "0.001,0.001", "--measurement-seed", "2", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "loop                    disturbance: uniform" in printed
    assert "true-state violations   X1 0, X2 0, U 0" in printed
    data = json.loads(out.read_text())
    for key in ("states", "measured_states", "disturbances", "violation_X1", "violation_X2",
                "violation_U"):
        assert key in data, key
    assert len(data["disturbances"]) == data["steps"] == 25
    assert data["settings"]["disturbance"]["seed"] == 7
    assert data["settings"]["measurement"]["std"] == [0.001, 0.001]
    assert data["violation_max"] == {"X1": 0.0, "X2": 0.0, "U": 0.0}
    assert data["conditions"].startswith("disturbance: uniform in [[-0.01, -0.02]")
    assert main(argv) == 0  # the same flags, the same run
    assert json.loads(out.read_text())["states"] == data["states"]


def test_a_disturbed_cli_run_that_turns_infeasible_keeps_its_data(tmp_path: Path,
                                                                   capsys) -> None:
    out = tmp_path / "run.json"
    path = with_tables(tmp_path, "[disturbance]\nlower = [0.0, 0.0]\nupper = [0.1, 0.1]\n"
                                 "seed = 1\n")
    assert main(["simulate", str(path), "--x0", "0.9,0.5", "--out", str(out)]) == 1
    assert "closed loop stopped" in capsys.readouterr().err
    data = json.loads(out.read_text())
    assert data["status"] == "infeasible" and data["steps"] >= 1
    assert len(data["disturbances"]) == data["steps"] == len(data["violation_X1"])
    assert max(data["violation_X1"]) > 0.01


def test_a_setup_says_whether_it_is_nominal() -> None:
    model = LinearDynamics(np.eye(2), np.ones((2, 1)))
    assert PlantSetup.of(model).nominal and PlantSetup.of(model).describe() == "nominal"
    noisy = PlantSetup.of(model, measurement={"std": [0.1, 0.1]})
    assert not noisy.nominal and "measurement noise: gaussian" in noisy.describe()
    assert not PlantSetup.of(model, lambda x, u: x).nominal


def test_a_plant_of_another_kind_a_continuous_time_nonlinear_spring(msd, tmp_path: Path) -> None:
    (tmp_path / "hardening.py").write_text(
        "import casadi\n\n"
        "def f(x, u):\n"
        "    return casadi.vertcat(x[1], -2.0 * x[0] - 0.5 * x[0] ** 3 - 0.4 * x[1] + u[0])\n")
    path = with_tables(tmp_path, '[plant]\nkind = "continuous"\nf = "hardening:f"\nnx = 2\n'
                                 'nu = 1\ndt = 0.1\nsubsteps = 4\n')
    cfg = load_config(path)
    _, mpc = msd
    run = simulate(mpc, cfg.simulation.x0, 60, **cfg.loop())
    nominal = simulate(mpc, cfg.simulation.x0, 60)
    assert run.success and run.conditions.startswith("plant: ContinuousDynamics")
    assert np.allclose(run.states[1], cfg.plant.step(run.states[0], run.inputs[0]))
    assert np.abs(run.states[1:10] - nominal.states[1:10]).max() > 1e-4
    # the linear part is the model's: the cubic term is the mismatch, small near the origin
    assert np.abs(run.states[1:10] - nominal.states[1:10]).max() < 0.1


@pytest.mark.parametrize("table", ['[disturbance]\nstd = [0.1, 0.1]\n',
                                   '[measurement]\nstd = [0.1, 0.1]\n',
                                   '[plant]\nkind = "linear"\nA = [[1.0, 0.1], [0.0, 1.0]]\n'
                                   'B = [[0.0], [0.1]]\n'])
def test_a_sweep_refuses_a_loop_that_is_not_the_models(tmp_path: Path, table: str) -> None:
    from hcmpc.sweep import sweep

    name = table.split("]")[0][1:]
    with pytest.raises(ConfigError, match="nominal closed loop") as err:
        sweep(with_tables(tmp_path, table), N="10", Ntilde="4", certify=False)
    assert err.value.field == name


#: a complete table per field of [disturbance] and [measurement], that field not at its default
COMPLETE = {
    ("disturbance", "kind"): {"kind": "gaussian", "std": (0.125, 0.25)},
    ("disturbance", "lower"): {"lower": (-0.375, -0.125), "upper": (0.5, 0.5)},
    ("disturbance", "upper"): {"lower": (-0.5, -0.5), "upper": (0.375, 0.625)},
    ("disturbance", "std"): {"std": (0.375, 0.0)},
    ("disturbance", "seed"): {"lower": (-0.5, -0.5), "upper": (0.5, 0.5), "seed": 5},
    ("measurement", "std"): {"std": (0.125, 0.0625)},
    ("measurement", "seed"): {"std": (0.125, 0.0625), "seed": 9},
}
CLASSES = {"disturbance": DisturbanceSettings, "measurement": MeasurementSettings}


def test_every_field_has_a_complete_table() -> None:
    assert set(COMPLETE) == {(cls.TABLE, f.name) for cls in CLASSES.values()
                             for f in cls.declared()}


@pytest.mark.parametrize(("table", "name"), sorted(COMPLETE), ids=lambda v: str(v))
def test_each_field_reads_back_by_keyword_toml_and_flag(table: str, name: str,
                                                        tmp_path: Path) -> None:
    from hcmpc.cli._fieldflags import overrides as flag_overrides
    from hcmpc.cli.main import build_parser

    cls, values = CLASSES[table], COMPLETE[table, name]
    want = values[name]
    assert getattr(cls(**values), name) == want != cls.field(name).default
    toml = "\n".join(f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                     for k, v in values.items())
    cfg = load_config(with_tables(tmp_path, f"[{table}]\n{toml}\n"))
    assert getattr(getattr(cfg.run, table), name) == want
    assert cfg.run.sources[f"{table}.{name}"] == "file"
    for command in cls.field(name).spec.commands:
        argv = [command, str(MSD)]
        for key, value in values.items():
            text = ",".join(repr(float(x)) for x in value) if isinstance(value, tuple) \
                else str(value)
            argv.append(f"{cls.field(key).flag}={text}")
        given = flag_overrides(build_parser().parse_args(argv), command)
        by_flag = load_config(MSD, given)
        assert getattr(getattr(by_flag.run, table), name) == want, command
        assert by_flag.run.sources[f"{table}.{name}"] == "override"


def test_the_reference_has_the_tables_from_their_declarations() -> None:
    from hcmpc.config.reference import render_markdown
    from hcmpc.config.schema import TOP_LEVEL_KEYS

    page = render_markdown()
    assert {"plant", "disturbance", "measurement"} <= set(TOP_LEVEL_KEYS)
    for cls in CLASSES.values():
        assert f"### `[{cls.TABLE}]`" in page
        for field in cls.declared():
            assert f"| `{field.name}` | `{field.flag}` |" in page, field.key
    assert "the same keys as `[model]`" in page
