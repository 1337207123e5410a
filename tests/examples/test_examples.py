"""The examples a user copies run: every script, and every config under examples/ (short runs)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hcmpc.cli.main import main
from hcmpc.config import load_config

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: script -> arguments that keep it short, and a line its output must contain
SCRIPTS = {
    "scalar.py": ([], "V/alpha = "),
    "mass_spring_damper.py": (["--steps", "200", "--plot", "msd.png"], "alpha_implicit in ["),
    "pendulum/run_pendulum.py": (["--steps", "25"], ">= J = "),
}


def _env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ, HCMPC_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("PYTHONWARNINGS", None)
    return env


def test_every_script_is_listed() -> None:
    found = {str(p.relative_to(EXAMPLES)) for p in EXAMPLES.rglob("*.py")
             if not p.name.endswith("_model.py")}
    assert found == set(SCRIPTS)


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_script_runs(script: str, tmp_path: Path) -> None:
    args, expected = SCRIPTS[script]
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=tmp_path,
                          env=_env(tmp_path), capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert expected in proc.stdout, proc.stdout
    if "--plot" in args:
        assert (tmp_path / args[args.index("--plot") + 1]).stat().st_size > 10_000


@pytest.mark.parametrize("config", sorted(str(p.relative_to(EXAMPLES))
                                          for p in EXAMPLES.rglob("*.toml")))
def test_config_simulates(config: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    cfg = load_config(EXAMPLES / config)
    steps = "8" if cfg.model_kind in ("quadrotor", "continuous", "nonlinear") else "30"
    assert main(["simulate", str(EXAMPLES / config), "--steps", steps]) == 0
    assert "completed" in capsys.readouterr().out


def test_new_examples_cover_the_issue() -> None:
    """A nonlinear model with its module beside the TOML, a continuous-time model, a polytope X1."""
    from hcmpc.sets import Polytope

    pendulum = load_config(EXAMPLES / "pendulum" / "pendulum.toml")
    assert pendulum.model_kind == "continuous" and pendulum.problem.dynamics.dt == 0.05
    assert (EXAMPLES / "pendulum" / "pendulum_model.py").is_file()
    msd = load_config(EXAMPLES / "mass_spring_damper.toml")
    assert isinstance(msd.problem.X1, Polytope) and msd.problem.dynamics.dt == 0.1
