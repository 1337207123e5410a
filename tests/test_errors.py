"""Error table (issue 4): bad configurations raise typed errors naming the field.

Each row is a TOML document (the scalar example with one thing broken) and,
where the row needs one, a user module written next to it. The same table runs
through the library (``load_config`` and building the controller, asserting
type and message) and through the CLI (exit code 2, one ``hcmpc: error:``
line, no traceback).
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from hcmpc.cli.main import main
from hcmpc.config import load_config
from hcmpc.exceptions import BackendUnavailableError, ConfigError, HCMPCError

ROOT = Path(__file__).resolve().parents[1]
SCALAR = (ROOT / "examples" / "scalar.toml").read_text()


MODEL_BLOCK = '[model]\nkind = "linear"\nA = [[1.5]]\nB = [[1.0]]\n'
assert MODEL_BLOCK in SCALAR
NO_MODEL = SCALAR.replace(MODEL_BLOCK, "")


def edit(old: str, new: str, text: str = SCALAR) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def add(extra: str, text: str = SCALAR) -> str:
    return text + "\n" + extra + "\n"


@dataclass(frozen=True)
class Case:
    id: str
    toml: str
    match: str
    error: type[HCMPCError] = ConfigError
    files: dict[str, str] = field(default_factory=dict)
    raw: bytes | None = None


CONTINUOUS_MODEL = """
[model]
kind = "continuous"
f = "{module}:f"
nx = 1
nu = 1
dt = 0.1
"""


def _model(module: str) -> str:
    text = SCALAR.split("[cost]")[1]
    return CONTINUOUS_MODEL.format(module=module) + "[cost]" + text


CASES = [
    Case("malformed-toml", edit("[model]", "[model"), r"malformed TOML.*line 1, column"),
    Case("malformed-value", edit("A = [[1.5]]", "A = [[1.5]"), r"malformed TOML.*line \d+"),
    Case("not-utf8", "", r"not UTF-8", raw=b"[model]\nkind = \"\xff\"\n"),
    Case("unknown-top-key", edit("[simulation]", "[simulaton]"),
         r"simulaton: unknown key 'simulaton' at the top level \(did you mean 'simulation'\?\)"),
    Case("unknown-cost-key", edit("Q = [[1.0]]", "Qq = [[1.0]]"),
         r"cost\.Qq: unknown key 'Qq' in \[cost\] \(did you mean 'Q'\?\)"),
    Case("unknown-set-key", edit("[sets.X1]\nlower", "[sets.X1]\nlowr"),
         r"sets\.X1\.lowr: unknown key 'lowr' in \[sets\.X1\] \(did you mean 'lower'\?\)"),
    Case("unknown-simulation-key", edit("steps = 200", "stepz = 200"),
         r"simulation\.stepz: unknown key 'stepz'.*did you mean 'steps'"),
    Case("unknown-model-kind", edit('kind = "linear"', 'kind = "lineer"'),
         r"model\.kind: unknown model kind 'lineer' \(did you mean 'linear'\?\)"),
    Case("model-not-table", 'model = "linear"\n' + NO_MODEL,
         r"model: expected a table, got string 'linear'"),
    Case("missing-model", NO_MODEL, r"model: missing required table \[model\]"),
    Case("A-not-square", edit("A = [[1.5]]", "A = [[1.5, 0.0]]"),
         r"model\.A: expected a square matrix, got shape \(1, 2\)"),
    Case("B-wrong-rows", edit("B = [[1.0]]", "B = [[1.0], [2.0]]"),
         r"model\.B: expected shape \(1, n\) \(one row per state"),
    Case("ragged-matrix", edit("A = [[1.5]]", "A = [[1.5, 0.0], [1.0]]"),
         r"model\.A: rows must all have the same non-zero length, got lengths \[1, 2\]"),
    Case("non-numeric-entry", edit("A = [[1.5]]", 'A = [["a"]]'),
         r"model\.A\[0\]\[0\]: expected a number, got string 'a'"),
    Case("bool-entry", edit("R = [[16.0]]", "R = [[true]]"),
         r"cost\.R\[0\]\[0\]: expected a number, got boolean True"),
    Case("nan-entry", edit("A = [[1.5]]", "A = [[nan]]"), r"model\.A\[0\]\[0\]: expected a number, got nan"),
    Case("inf-entry", edit("Q = [[1.0]]", "Q = [[inf]]"),
         r"cost\.Q\[0\]\[0\]: expected a finite number, got inf"),
    Case("matrix-as-string", edit("Q = [[1.0]]", 'Q = "1.0"'),
         r"cost\.Q: expected a matrix \(an array of rows"),
    Case("scalar-for-wider-matrix", edit("B = [[1.0]]", "B = 1.0").replace(
        "A = [[1.5]]", "A = [[1.5, 0.0], [0.0, 1.0]]"),
         r"model\.B: expected a matrix \(an array of rows"),
    Case("Q-wrong-shape", edit("Q = [[1.0]]", "Q = [[1.0, 0.0], [0.0, 1.0]]"),
         r"cost\.Q: expected shape \(1, 1\) \(nx = 1\), got \(2, 2\)"),
    Case("Q-not-pd", edit("Q = [[1.0]]", "Q = [[-1.0]]"),
         r"cost\.Q: must be positive definite.*smallest eigenvalue is -1"),
    Case("R-not-pd", edit("R = [[16.0]]", "R = [[0.0]]"), r"cost\.R: must be positive definite"),
    Case("N-below-2", edit("N = 5", "N = 1"), r"horizon\.N: HC-MPC needs N >= 2, got N = 1"),
    Case("Ntilde-below-2", edit("Ntilde = 3", "Ntilde = 1"),
         r"horizon\.Ntilde: HC-MPC needs Ntilde >= 2, got Ntilde = 1"),
    Case("Ntilde-above-N", edit("Ntilde = 3", "Ntilde = 6"),
         r"horizon\.Ntilde: Ntilde = 6 exceeds N = 5; choose 2 <= Ntilde <= N"),
    Case("N-float", edit("N = 5", "N = 5.0"), r"horizon\.N: expected an integer, got number 5\.0"),
    Case("box-inconsistent", edit("lower = [-5.0]\nupper = [5.0]\n[sets.X2]",
                                  "lower = [5.0]\nupper = [-5.0]\n[sets.X2]"),
         r"sets\.X1: lower\[0\] = 5\.0 > upper\[0\] = -5\.0: the box is empty"),
    Case("box-empty-bounds", edit("[sets.X1]\nlower = [-5.0]", "[sets.X1]\nlower = []"),
         r"sets\.X1\.lower: expected a non-empty array"),
    Case("box-wrong-size", edit("[sets.X1]\nlower = [-5.0]", "[sets.X1]\nlower = [-5.0, -5.0]"),
         r"sets\.X1\.lower: expected 1 entries \(one bound per state, nx = 1"),
    Case("inputs-unbounded", edit("[inputs]\nlower = [-5.0]\nupper = [5.0]",
                                  "[inputs]\nlower = [-5.0]\nupper = [inf]"),
         r"inputs: U must be compact"),
    Case("zero-not-in-U", edit("[inputs]\nlower = [-5.0]", "[inputs]\nlower = [1.0]"),
         r"inputs: 0 must lie in U"),
    Case("zero-not-in-X1", edit("[sets.X1]\nlower = [-5.0]", "[sets.X1]\nlower = [1.0]"),
         r"sets\.X1: 0 must lie in X1"),
    Case("X1-not-in-X2", edit("[sets.X2]\nlower = [-15.0]\nupper = [15.0]",
                              "[sets.X2]\nlower = [-3.0]\nupper = [3.0]"),
         r"sets\.X1: X1 must lie inside X2 .*reaches 5"),
    Case("polytope-rows-mismatch", edit("[sets.X1]\nlower = [-5.0]\nupper = [5.0]",
                                        "[sets.X1]\nH = [[1.0], [-1.0]]\nh = [5.0]"),
         r"sets\.X1\.h: expected 2 entries \(one per row of H\), got 1"),
    Case("polytope-empty", edit("[sets.X1]\nlower = [-5.0]\nupper = [5.0]",
                                "[sets.X1]\nH = [[1.0], [-1.0]]\nh = [-1.0, -1.0]"),
         r"sets\.X1: the polytope \{x : H x <= h\} is empty"),
    Case("box-and-polytope", edit("[sets.X1]\nlower = [-5.0]", "[sets.X1]\nH = [[1.0]]\nh = [1.0]\nlower = [-5.0]"),
         r"sets\.X1: give either lower/upper \(a box\) or H/h \(a polytope\), not both"),
    Case("cbf-gamma", edit("[sets.X1]\nlower = [-5.0]\nupper = [5.0]",
                           '[sets.X1]\nkind = "cbf"\ngamma = 1.5\na = [[-1.0]]\nb = [5.0]'),
         r"sets\.X1\.gamma: expected a number in \(0\.0, 1\.0\], got 1\.5"),
    Case("unknown-set-kind", edit("[sets.X1]\nlower = [-5.0]", '[sets.X1]\nkind = "boxx"\nlower = [-5.0]'),
         r"sets\.X1\.kind: expected one of .*got 'boxx' \(did you mean 'box'\?\)"),
    Case("keep-out-radius", add('[sets.ball]\nkind = "keep-out"\ncenter = [1.0]\nradius = -1.0'),
         r"sets\.ball\.radius: expected a number >= 0\.0, got -1\.0"),
    Case("unknown-set-reference", add('[sets.X3]\nparts = ["X1", "velocity"]'),
         r"sets\.X3\.parts\[1\]: no set named 'velocity'"),
    Case("set-cycle", add('[sets.A]\nparts = ["B"]\n[sets.B]\nparts = ["A"]'),
         r"sets refer to each other in a cycle: A -> B -> A"),
    Case("x0-wrong-size", edit("x0 = [5.0]", "x0 = [5.0, 1.0]"),
         r"simulation\.x0: expected 1 entries \(one per state, nx = 1\), got 2"),
    Case("x0-non-numeric", edit("x0 = [5.0]", 'x0 = ["five"]'),
         r"simulation\.x0\[0\]: expected a number, got string 'five'"),
    Case("steps-zero", edit("steps = 200", "steps = 0"),
         r"simulation\.steps: expected an integer >= 1, got 0"),
    Case("unknown-backend", add('[solver]\nbackend = "gurobi"'),
         r"solver\.backend: unknown backend 'gurobi'; available backends: daqp \(pip install daqp\)"
         r".*osqp \(pip install \"hcmpc\[osqp\]\"\)"),
    Case("backend-misspelt", add('[solver]\nbackend = "daqq"'),
         r"unknown backend 'daqq' \(did you mean 'daqp'\?\)"),
    Case("backend-cannot-solve", add('[solver]\nbackend = "daqp"').replace("[sets.X2]\nlower = [-15.0]\nupper = [15.0]",
                 '[sets.X2]\nkind = "norm-bound"\nradius = 15.0'),
         r"solver\.backend: backend 'daqp' cannot solve"),
    Case("backend-option-unknown", add('[solver]\nbackend = "daqp"\n[solver.options]\nprimal_toll = 1e-9'),
         r"solver\.options: unknown daqp backend options \['primal_toll'\]"),
    Case("sigma-outside", add("[certify]\nsigma = [0.5, 1.2, 0.5, 0.5]"),
         r"certify\.sigma\[1\]: decay rates must lie in \(0, 1\), got 1\.2"),
    Case("sigma-zero", add("[certify]\nsigma = [0.0, 0.5, 0.5, 0.5]"),
         r"certify\.sigma\[0\]: decay rates must lie in \(0, 1\), got 0\.0"),
    Case("sigma-length", add("[certify]\nsigma = [0.5]"),
         r"certify\.sigma: expected 4 entries \(sigma1, sigma2, sigma3, sigma4\), got 1"),
    Case("certify-mode", add('[certify]\nmode = "apriori"'),
         r"certify\.mode: expected one of 'a-priori', 'a-posteriori', got 'apriori' \(did you mean 'a-priori'\?\)"),
    Case("holdability-c", add("[certify]\nholdability_c = 0.5"),
         r"certify\.holdability_c: expected a number >= 1\.0, got 0\.5"),
    Case("schedule-and-horizon", add('[[schedule]]\nset = "X1"\nlength = 5'),
         r"horizon: a config with \[\[schedule\]\] takes its horizon from the segment lengths"),
    Case("schedule-length", edit("[horizon]\nN = 5\nNtilde = 3", '[[schedule]]\nset = "X1"\nlength = 0'),
         r"schedule\[0\]\.length: expected an integer >= 1, got 0"),
    Case("model-wrong-output-size", _model("cfg_err_out"), r"model\.f: must return 1 values",
         files={"cfg_err_out.py": "import casadi as ca\ndef f(x, u):\n    return ca.vertcat(x, u)\n"}),
    Case("model-import-error", _model("cfg_err_missing_module"),
         r"model\.f: could not import module 'cfg_err_missing_module'"),
    Case("model-missing-function", _model("cfg_err_nofun"),
         r"model\.f: module 'cfg_err_nofun' has no attribute 'f'", files={"cfg_err_nofun.py": "g = 1\n"}),
    Case("user-model-raises", edit('kind = "linear"\nA = [[1.5]]\nB = [[1.0]]', 'kind = "cfg_err_raise:build"'),
         r"model\.kind: calling cfg_err_raise:build\(\) raised RuntimeError: boom",
         files={"cfg_err_raise.py": "def build():\n    raise RuntimeError('boom')\n"}),
    Case("user-model-wrong-type", edit('kind = "linear"\nA = [[1.5]]\nB = [[1.0]]', 'kind = "cfg_err_type:build"'),
         r"model\.kind: cfg_err_type:build must return an HCMPCProblem or a Dynamics object.*returned int",
         files={"cfg_err_type.py": "def build():\n    return 3\n"}),
    Case("continuous-dt", _model("cfg_err_dt").replace("dt = 0.1", "dt = -0.1"),
         r"model\.dt: expected a number > 0\.0, got -0\.1",
         files={"cfg_err_dt.py": "def f(x, u):\n    return -x + u\n"}),
]

assert len(CASES) >= 30


def write_case(case: Case, folder: Path) -> Path:
    for name, text in case.files.items():
        (folder / name).write_text(text)
    path = folder / f"{case.id}.toml"
    if case.raw is not None:
        path.write_bytes(case.raw)
    else:
        path.write_text(case.toml)
    return path


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_error_table_library(case: Case, tmp_path: Path) -> None:
    path = write_case(case, tmp_path)
    with pytest.raises(case.error, match=case.match) as info:
        cfg = load_config(path)
        cfg.run.controller()
    if isinstance(info.value, ConfigError):
        assert isinstance(info.value, ValueError)
        assert str(info.value).startswith(info.value.field + ": ")


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_error_table_cli(case: Case, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = write_case(case, tmp_path)
    code = main(["simulate", str(path)])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hcmpc: error: ")
    assert re.search(case.match, lines[0]), lines[0]
    assert "Traceback" not in err


def test_missing_file_and_unknown_builtin(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"config: no file '.*nope\.toml' and no built-in config"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match=r"\(did you mean 'scalar'\?\).*built-in configs: .*quadrotor"):
        load_config("scalr")


def test_cli_unknown_backend_flag(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", "scalar", "--backend", "nope"])
    err = capsys.readouterr().err
    assert code == 2
    assert "unknown backend 'nope'" in err and "available backends: daqp" in err


def test_backend_unavailable_is_reported(monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A registered backend whose package is missing: exit 2 with the install hint."""
    from hcmpc import backends as registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))  # undone after the test
    registry.register_backend("ghost", "hcmpc_no_such_module", "X",
                              registry.Capabilities(install_hint="pip install ghost"))
    code = main(["simulate", "scalar", "--backend", "ghost"])
    err = capsys.readouterr().err
    assert code == 2
    assert "install it with: pip install ghost" in err
    assert "Traceback" not in err
    with pytest.raises(BackendUnavailableError):
        load_config("scalar", {"solver": {"backend": "ghost"}}).run.controller()


def test_cli_bad_x0_flag(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "scalar", "--x0", "abc"]) == 2
    assert "--x0[0]: expected a comma-separated list of numbers, got 'abc'" in capsys.readouterr().err
    assert main(["simulate", "scalar", "--x0=nan"]) == 2
    assert "--x0[0]: expected a number, got nan" in capsys.readouterr().err


def test_cli_certify_x0_outside_X1(capsys: pytest.CaptureFixture[str]) -> None:
    """Certificates assume x0 in X1: exit 2 before any certificate is computed."""
    code = main(["certify", "scalar", "--x0", "7", "--mode", "a-posteriori"])
    err = capsys.readouterr().err
    assert code == 2
    assert "--x0: x0 = [7.0] lies outside X1" in err


def test_cli_certify_sigma_outside(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["certify", "scalar", "--sigma", "0.5,0.5,1.5,0.5"])
    err = capsys.readouterr().err
    assert code == 2
    assert "--sigma[2]: decay rates must lie in (0, 1), got 1.5" in err


def test_debug_flag_shows_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(edit("N = 5", "N = 1"))
    assert main(["--debug", "simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "hcmpc: error: horizon.N" in err
    assert main(["simulate", str(path), "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_console_script_error_line(tmp_path: Path) -> None:
    """The installed entry point: exit 2, one line, no traceback."""
    path = tmp_path / "bad.toml"
    path.write_text(edit("Q = [[1.0]]", "Q = [[-1.0]]"))
    script = Path(sys.executable).parent / "hcmpc"
    command = [str(script)] if script.exists() else [sys.executable, "-m", "hcmpc.cli"]
    proc = subprocess.run(
        [*command, "simulate", str(path)],
        check=False, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    expected = ("hcmpc: error: cost.Q: must be positive definite (Assumption 1 needs l positive "
                "definite); smallest eigenvalue is -1")
    assert proc.stderr.strip().splitlines() == [expected]
