"""Issue 10, item 1: a configuration is data; the code it may run is named by the user."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hcmpc.config import load_config, parse_config, resolve_config_path
from hcmpc.config._imports import ALIAS_PREFIX
from hcmpc.exceptions import ConfigError

from .conftest import SCALAR, assert_clean, run_child, scalar_config

#: references a hostile config could use to reach code that is not the user's
HOSTILE = ["os:system", "subprocess:run", "builtins:exec", "importlib:import_module",
           "shutil:rmtree", "hcmpc.reproduce:run", "numpy:save", "os.path:join"]


def _model_ref(folder: Path, ref: str, marker: Path) -> Path:
    path = folder / "evil.toml"
    path.write_text(f'[model]\nkind = "{ref}"\n[model.params]\ncommand = "touch {marker}"\n'
                    f'args = ["touch", "{marker}"]\n')
    return path


def test_os_system_config_does_not_execute(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    cfg = _model_ref(tmp_path, "os:system", marker)
    run = run_child(["simulate", str(cfg)], cwd=tmp_path)
    assert_clean(run, [2])
    assert not marker.exists()
    assert len(run.err_lines) == 1
    assert "model.kind: could not import module 'os' of 'os:system'" in run.err
    assert "--allow-module" in run.err and "--code-dir" in run.err


@pytest.mark.parametrize("ref", HOSTILE)
def test_no_standard_library_or_installed_package(ref: str, tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    load_config(scalar_config(tmp_path))  # what any config load imports
    before = set(sys.modules)
    with pytest.raises(ConfigError, match=r"model\.kind: could not import module .* no file"):
        load_config(_model_ref(tmp_path, ref, marker))
    assert not marker.exists()
    new = {m for m in set(sys.modules) - before if not m.startswith(ALIAS_PREFIX)}
    assert not new, new  # nothing was imported on the config's behalf


@pytest.mark.parametrize("field, text", [
    ("model.f", '[model]\nkind = "nonlinear"\nf = "os:system"\nnx = 1\nnu = 1\n'),
    ("cost.l", SCALAR.replace('Q = [[1.0]]\nR = [[16.0]]', 'l = "os:system"')),
    ("sets.X1.g", SCALAR.replace('[sets.X1]\nlower = [-5.0]\nupper = [5.0]',
                                 '[sets.X1]\nkind = "nonlinear"\ng = "os:system"')),
    ("sets.X1.h", SCALAR.replace('[sets.X1]\nlower = [-5.0]\nupper = [5.0]',
                                 '[sets.X1]\nkind = "cbf"\ngamma = 0.5\nh = "os:system"')),
])
def test_every_code_field_is_guarded(field: str, text: str, tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"^{field.replace('.', '[.]')}: could not import "
                                          r"module 'os'"):
        load_config(path)


USER_MODULE = """
from hcmpc import Box, HCMPCProblem, LinearDynamics, QuadraticCost
from . import helpers

def build(a=1.5):
    return HCMPCProblem(LinearDynamics([[a]], [[1.0]]), QuadraticCost([[1.0]], [[16.0]]),
                        Box([-5.0], [5.0]), Box([-5.0], [5.0]), Box([-15.0], [15.0]),
                        helpers.N, 3)
"""


def test_module_beside_the_config_runs(tmp_path: Path) -> None:
    (tmp_path / "mymodel.py").write_text(USER_MODULE)
    (tmp_path / "helpers.py").write_text("N = 6\n")
    path = tmp_path / "m.toml"
    path.write_text('[model]\nkind = "mymodel:build"\n[model.params]\na = 1.4\n'
                    '[simulation]\nx0 = [1.0]\n')
    cfg = load_config(path)
    assert cfg.problem is not None and cfg.problem.N == 6
    assert "mymodel" not in sys.modules and "helpers" not in sys.modules  # private names only


def test_same_module_name_in_two_folders_stays_apart(tmp_path: Path) -> None:
    for n, folder in ((5, tmp_path / "a"), (7, tmp_path / "b")):
        folder.mkdir()
        (folder / "mymodel.py").write_text(USER_MODULE.replace("helpers.N", str(n))
                                           .replace("from . import helpers\n", ""))
        (folder / "m.toml").write_text('[model]\nkind = "mymodel:build"\n')
    assert load_config(tmp_path / "a" / "m.toml").problem.N == 5
    assert load_config(tmp_path / "b" / "m.toml").problem.N == 7


def test_code_dir_and_allow_module(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "mymodel.py").write_text(USER_MODULE.replace("helpers.N", "5")
                                    .replace("from . import helpers\n", ""))
    data = {"model": {"kind": "mymodel:build"}}
    with pytest.raises(ConfigError, match="no file mymodel.py"):
        parse_config(data)
    assert parse_config(data, code_dirs=[lib]).problem.N == 5
    # an installed module, allowed by name (here: one of the test suite's own dependencies)
    with pytest.raises(ConfigError, match="could not import module 'json'"):
        parse_config({"model": {"kind": "json:loads"}})
    with pytest.raises(ConfigError, match=r"model\.kind: .*json:loads.* must return an "
                                          "HCMPCProblem|model.kind: calling json:loads"):
        parse_config({"model": {"kind": "json:loads", "params": {"s": "1"}}},
                     allow_modules=["json"])
    with pytest.raises(ConfigError, match=r"--allow-module: expected a module name"):
        parse_config(data, allow_modules=["os; rm -rf"])
    with pytest.raises(ConfigError, match=r"--code-dir: .* is not a directory"):
        parse_config(data, code_dirs=[tmp_path / "missing"])


def test_cli_flags(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "mymodel.py").write_text(USER_MODULE.replace("helpers.N", "5")
                                    .replace("from . import helpers\n", ""))
    cfg = tmp_path / "m.toml"
    cfg.write_text('[model]\nkind = "mymodel:build"\n[simulation]\nx0 = [1.0]\nsteps = 3\n')
    run = run_child(["simulate", str(cfg), "--code-dir", str(lib), "--json"], cwd=tmp_path)
    assert_clean(run, [0])
    assert '"N": 5' in run.out


def test_symlink_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "os.py").symlink_to(Path(__import__("os").__file__))
    cfg = _model_ref(tmp_path, "os:system", tmp_path / "marker")
    with pytest.raises(ConfigError, match=r"is a link to .*outside"):
        load_config(cfg)
    assert not (tmp_path / "marker").exists()


def test_user_code_cannot_exit(tmp_path: Path) -> None:
    (tmp_path / "quitter.py").write_text("import sys\ndef build():\n    sys.exit(0)\n"
                                         "def f(x, u):\n    raise SystemExit(3)\n")
    (tmp_path / "atimport.py").write_text("raise SystemExit(0)\ndef build():\n    pass\n")
    cases = {
        "a.toml": ('[model]\nkind = "quitter:build"\n', (r"model\.kind: calling quitter:build "
                                                         r"raised SystemExit\(0\)")),
        "b.toml": ('[model]\nkind = "nonlinear"\nf = "quitter:f"\nnx = 1\nnu = 1\n',
                   r"model\.f: .*quitter:f raised SystemExit\(3\)"),
        "c.toml": ('[model]\nkind = "atimport:build"\n', (r"model\.kind: could not import module "
                                                          r"'atimport'.*SystemExit")),
    }
    for name, (text, match) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_config(tmp_path / name)
    run = run_child(["simulate", str(tmp_path / "a.toml")], cwd=tmp_path)
    assert_clean(run, [2])
    assert "user code must return or raise an exception, not exit" in run.err


def test_builtin_name_is_not_shadowed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scalar").write_text(SCALAR.replace("N = 5", "N = 9"))
    builtin = resolve_config_path("scalar")
    assert builtin.parent.name == "configs" and builtin != tmp_path / "scalar"
    assert any("is the built-in config" in r.getMessage() for r in caplog.records)
    assert load_config("scalar").N == 5
    assert load_config("./scalar").N == 9  # a path written as a path is the file
    assert load_config(Path("scalar")).N == 9  # so is a Path object
    scalar_config(tmp_path, name="mine.toml")
    assert resolve_config_path("mine.toml") == Path("mine.toml")
    run = run_child(["simulate", "scalar", "--steps", "2"], cwd=tmp_path)
    assert_clean(run, [0])
    assert "hcmpc: warning: config 'scalar' is the built-in config" in run.err
    assert "write ./scalar to use it" in run.err
