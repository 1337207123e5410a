"""Soft sets from the command line: ``--soft-X1``/``--penalty-X1`` (and ``X2``) are the
``[sets.X1] soft``/``penalty`` keys, and ``hcmpc simulate --json`` reports ``slack_max``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli.main import build_parser, main
from hcmpc.config import load_config
from hcmpc.sets.soft import DEFAULT_PENALTY, HARD, SoftSet

ROOT = Path(__file__).resolve().parents[2]
MSD = str(ROOT / "examples" / "mass_spring_damper.toml")


@pytest.mark.parametrize("command", ["simulate", "certify", "sweep"])
@pytest.mark.parametrize("name", ["X1", "X2"])
def test_flags_are_the_toml_keys(command: str, name: str) -> None:
    extra: list[str] = []
    argv = [command, MSD, *extra, f"--soft-{name}", f"--penalty-{name}", "250.5"]
    given = flag_overrides(build_parser().parse_args(argv), command)
    assert given[f"sets.{name}"] == {"soft": True, "penalty": 250.5}
    problem = load_config(MSD, given).run.problem
    assert getattr(problem, f"soft_{name}") == SoftSet(soft=True, penalty=250.5)
    assert getattr(problem, f"soft_{'X2' if name == 'X1' else 'X1'}") == HARD
    only_soft = flag_overrides(build_parser().parse_args([command, MSD, *extra,
                                                          f"--soft-{name}"]), command)
    assert getattr(load_config(MSD, only_soft).run.problem, f"soft_{name}").penalty \
        == DEFAULT_PENALTY
    untouched = flag_overrides(build_parser().parse_args([command, MSD, *extra]), command)
    assert load_config(MSD, untouched).run.problem.soft_X1 == HARD


@pytest.mark.parametrize("argv, flag", [
    (["--soft-X1", "--penalty-X1", "0"], "--penalty-X1"),
    (["--soft-X2", "--penalty-X2", "-3"], "--penalty-X2"),
    (["--penalty-X1", "5"], "--penalty-X1"),  # a penalty without soft
])
def test_bad_flags_are_refused_naming_the_flag(argv: list[str], flag: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", MSD, *argv]) == 2
    assert capsys.readouterr().err.startswith(f"hcmpc: error: {flag}")


def test_simulate_reports_the_slacks(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", MSD, "--x0", "1.3,0.8", "--json"]) == 1  # hard: infeasible
    capsys.readouterr()
    assert main(["simulate", MSD, "--x0", "1.3,0.8", "--soft-X1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "completed" and data["truncated"] is False
    assert data["slack_max"] > 0.1 and data["slack_max"] == max(data["slacks"])
    assert len(data["slacks"]) == data["steps"] and data["slacks"][-1] == 0.0
    assert main(["simulate", MSD, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["slack_max"] == 0.0
    assert main(["simulate", MSD, "--x0", "1.3,0.8", "--soft-X1"]) == 0
    assert "largest slack           0.3666" in capsys.readouterr().out


def test_export_refuses_a_soft_set(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = Path(MSD).read_text().replace("[sets.X2]", "[sets.X2]\nsoft = true")
    config = tmp_path / "soft.toml"
    config.write_text(text)
    assert main(["export", str(config), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hcmpc: error: sets.X2.soft: hcmpc export writes C for hard sets")
