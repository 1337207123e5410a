"""RunSpec: one description of a run, one key, one controller factory (issue 26)."""

from __future__ import annotations

import ast
import builtins
import json
import pickle
from pathlib import Path

import pytest

import hcmpc
from hcmpc.cli.main import main
from hcmpc.config import load_config, parse_config, read_toml, resolve_config_path
from hcmpc.controller import HCMPC, MPC
from hcmpc.runspec import RunSpec, WorkerEnvironment
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.settings.run import SimulationSettings
from hcmpc.sweep import sweep
from hcmpc.sweep.api import sweep_run

SRC = Path(hcmpc.__file__).resolve().parent
SCALAR = resolve_config_path("scalar")


@pytest.fixture(scope="module")
def run() -> RunSpec:
    return load_config("scalar").run


def _roundtrip(spec: RunSpec) -> RunSpec:
    return pickle.loads(pickle.dumps(spec))


# -- pickling and the key --------------------------------------------------------------------
def test_a_config_run_pickles_without_its_problem_and_keeps_its_key(run: RunSpec) -> None:
    back = _roundtrip(run)
    assert back.key == run.key and back.problem is None  # validated again where it is used
    assert back.config_data == run.config_data and back.source == run.source
    assert back.family.N == run.family.N and back.settings_dict() == run.settings_dict()
    assert _roundtrip(back).key == run.key


def test_a_problem_run_pickles_with_its_problem(run: RunSpec) -> None:
    spec = RunSpec.of_problem(run.hc_problem)
    back = _roundtrip(spec)
    assert back.key == spec.key and back.problem is not None and back.config_data is None


def test_the_workers_validate_the_data_without_reading_the_file(
        run: RunSpec, monkeypatch: pytest.MonkeyPatch) -> None:
    back = _roundtrip(run)

    def refuse(*args, **kwargs):
        raise AssertionError("the config file was read again")

    monkeypatch.setattr("hcmpc.config._loader.read_toml", refuse)
    assert back.hc_problem is not None and back.hc_problem.Ntilde == run.hc_problem.Ntilde


@pytest.mark.parametrize("change", [
    {"simulation": {"steps": 50}}, {"simulation": {"tol": 1e-8}},
    {"simulation": {"warm_start": False}}, {"simulation": {"stop_at_convergence": False}},
    {"solver": {"backend": "osqp"}}, {"solver": {"aux_backend": "osqp"}},
    {"solver": {"options": {"daqp.primal_tol": 1e-7}}},
    {"certify": {"sigma": "auto"}}, {"certify": {"samples": 100}},
    {"horizon": {"N": 7}}, {"cost": {"R": [[10.0]]}},
])
def test_the_key_changes_with_what_a_result_depends_on(run: RunSpec, change: dict) -> None:
    other = load_config("scalar", change).run
    assert other.key != run.key


def test_the_key_ignores_how_the_run_is_executed_and_where_its_settings_came_from(
        run: RunSpec) -> None:
    same = run.replace(execution=ExecutionOptions(workers=4),
                       environment=WorkerEnvironment(limits={"max_steps": 3}, env={"HCMPC_X": "1"},
                                                     log_level=10),
                       allow_solver_options=("ipopt.output_file",),
                       sources={"simulation.steps": "override"})
    assert same.key == run.key
    assert run.replace(certify=None).key != run.key  # closed loops only is another run
    # a flag and the same value written in the file: the same run
    steps = run.simulation.steps
    data = read_toml(SCALAR)
    assert parse_config(data, {"simulation": {"steps": steps}}).run.key == \
        parse_config(data).run.key
    # the [certify] steps left to the run's steps, or written as the same number
    assert run.replace(certify=run.certify.replace(steps=steps)).key == run.key


def test_the_sources_of_every_setting(run: RunSpec) -> None:
    cfg = load_config("scalar", {"simulation": {"steps": 9, "x0": None},
                                 "certify": {"samples": 11}})
    sources = cfg.run.sources
    assert sources["simulation.steps"] == "override" and sources["certify.samples"] == "override"
    assert sources["simulation.x0"] == "file" and sources["horizon.N"] == "file"
    assert sources["simulation.tol"] == "default" and sources["solver.backend"] == "default"
    assert set(sources.values()) <= {"default", "file", "override"}
    assert len(sources) == 2 + 5 + 3 + len(cfg.certify.declared()) + 5 + 2 + 3 + 2  # + disturbance,
    # noise, [target], S/u_prev
    assert sources["target.x"] == "default" and sources["cost.S"] == "default"
    assert cfg.simulation.steps == 9 and cfg.run.certify_options.steps == 9


def test_settings_dict_is_json_ready_and_holds_the_effective_settings(run: RunSpec) -> None:
    settings = json.loads(json.dumps(run.settings_dict()))
    assert set(settings) == {"simulation", "solver", "certify", "disturbance", "measurement"}
    assert settings["simulation"]["steps"] == run.simulation.steps
    assert settings["certify"]["steps"] == run.simulation.steps  # the run's, where none is set
    assert run.replace(certify=None).settings_dict()["certify"] is None


# -- the controller --------------------------------------------------------------------------
def test_controller_builds_from_the_spec(run: RunSpec) -> None:
    mpc = run.controller()
    assert isinstance(mpc, HCMPC) and (mpc.N, mpc.Ntilde) == (run.horizon.N, run.horizon.Ntilde)
    other = run.controller(7, 3, cache=mpc.cache)
    assert (other.N, other.Ntilde) == (7, 3) and other.cache is mpc.cache
    schedule = load_config(Path(__file__).parents[1] / "examples" / "scalar_schedule.toml")
    assert isinstance(schedule.run.controller(), MPC)


def _constructions(tree: ast.AST) -> list[str]:
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else (
                func.attr if isinstance(func, ast.Attribute) else None)
            if name in ("HCMPC", "MPC") and not (isinstance(func, ast.Attribute)
                                                  and ast.unparse(func.value).startswith("do_mpc")):
                names.append(name)
    return names


def test_run_controller_is_the_only_factory_of_controllers_from_settings() -> None:
    """HCMPC(...)/MPC(...) only in controller.py, runspec.py and outside the settings paths."""
    allowed = ("controller.py", "runspec.py", "reproduce/", "examples/", "certificates/")
    found: dict[str, list[str]] = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        calls = _constructions(ast.parse(path.read_text(encoding="utf-8")))
        if calls:
            found[rel] = calls
    outside = {rel: calls for rel, calls in found.items() if not rel.startswith(allowed)}
    # the nonlinear export's reference: the exported controller's own problem as the Python
    # sqp controller the C mirrors (never from settings)
    assert outside.pop("export/nonlinear.py", None) in (None, ["HCMPC", "MPC"])
    assert outside == {}
    assert sorted(found["runspec.py"]) == ["HCMPC", "MPC"]
    # certificates build controllers of their own auxiliary problems only, never from settings:
    # the global method's witness re-evaluation (a fresh run's and a resumed record's)
    certificates = {rel for rel in found if rel.startswith("certificates/")}
    assert certificates <= {"certificates/evidence/global_.py",
                            "certificates/evidence/checkpoint.py"}


def _imports(folder: Path) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for path in folder.rglob("*.py"):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
        out[path.relative_to(SRC).as_posix()] = names
    return out


def test_config_does_not_import_the_controller() -> None:
    for rel, names in _imports(SRC / "config").items():
        assert not {n for n in names if n == "hcmpc.controller"
                    or n.startswith("hcmpc.controller.")}, rel


def test_controller_solvers_and_problem_import_no_runspec_or_config() -> None:
    modules = {**_imports(SRC / "solvers")}
    for name in ("controller.py", "problem.py"):
        modules.update({k: v for k, v in _imports(SRC).items() if k == name})
    for rel, names in modules.items():
        bad = {n for n in names if n.split(".")[:2] in (["hcmpc", "runspec"], ["hcmpc", "config"])}
        assert not bad, (rel, bad)


def test_no_default_of_the_closed_loop_is_written_outside_its_declaration() -> None:
    default = SimulationSettings.field("steps").default
    for path in SRC.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert f"steps: int = {default}" not in text, path
        assert f"STEPS = {default}" not in text, path


# -- a sweep reads its config once -----------------------------------------------------------
def _count_reads(monkeypatch: pytest.MonkeyPatch, path: Path) -> list[str]:
    opened: list[str] = []
    real_open = builtins.open
    target = path.resolve()

    def counting_open(file, *args, **kwargs):
        if isinstance(file, (str, Path)) and Path(file).resolve() == target:
            opened.append(str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting_open)
    return opened


def test_a_sweep_reads_its_config_file_once(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "scalar.toml"
    path.write_text(SCALAR.read_text())
    opened = _count_reads(monkeypatch, path)
    result = sweep(str(path), N="5:6", Ntilde="2:3", workers=1, certify=False)
    assert len(opened) == 1 and result.source == str(path)
    assert result.spec == load_config(str(path)).run.replace(certify=None).key  # the run key


def test_hcmpc_sweep_reads_its_config_file_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "scalar.toml"
    path.write_text(SCALAR.read_text())
    opened = _count_reads(monkeypatch, path)
    code = main(["sweep", str(path), "--N", "5", "--Ntilde", "2:3", "--workers", "1",
                 "--no-certify", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and len(opened) == 1
    assert out["settings"]["simulation"]["steps"] == 200 and out["settings"]["certify"] is None


def test_a_sweep_of_a_run_is_the_sweep_of_its_config(run: RunSpec) -> None:
    by_path = sweep("scalar", N="5", Ntilde="3", workers=1, certify=False)
    by_run = sweep(sweep_run(load_config("scalar"), certify=False), N="5", Ntilde="3",
                   workers=1)
    assert by_run.spec == by_path.spec and [r.key for r in by_run.rows] == \
        [r.key for r in by_path.rows]
    with pytest.raises(hcmpc.exceptions.ConfigError, match="overrides"):
        sweep(run, N="5", Ntilde="3", overrides={"horizon": {"N": 6}})


def test_every_json_result_carries_its_settings(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "scalar", "--steps", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["simulation"]["steps"] == 20
    assert set(out["settings"]) == {"simulation", "solver", "certify", "disturbance",
                                    "measurement"}
