"""A certification's checkpoint is a shared store: another certification's units are kept."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcmpc.certificates import ExecutionOptions, certify
from hcmpc.cli.main import main
from hcmpc.config import load_config
from hcmpc.execution.store import Store

ARGS = ["certify", "mass_spring_damper", "--mode", "a-priori", "--N", "3", "--Ntilde", "2",
        "--steps", "1", "--json"]


def _runs(path: Path) -> list[str]:
    return [h["run"] for h in map(json.loads, path.read_text().splitlines()) if "key" not in h]


def test_cli_checkpoint_of_another_certification_keeps_its_units(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], count_units) -> None:
    ckpt = tmp_path / "shared.ckpt"
    assert main([*ARGS, "--checkpoint", str(ckpt)]) == 0
    first = ckpt.read_text()
    (run_a,) = _runs(ckpt)
    n_units = len(Store(ckpt).load(run=run_a))
    assert n_units > 1
    # another certification (other tolerance: other key) onto the same file, without --no-resume
    assert main([*ARGS, "--tolerance", "1e-5", "--checkpoint", str(ckpt)]) == 0
    assert ckpt.read_text().startswith(first)  # appended to, never truncated
    run_a2, run_b = _runs(ckpt)
    assert run_a2 == run_a != run_b
    assert len(Store(ckpt).load(run=run_a)) == n_units == len(Store(ckpt).load(run=run_b))
    # the first certification resumes from its own units: none is computed again
    ran = count_units()
    assert main([*ARGS, "--checkpoint", str(ckpt)]) == 0
    assert ran == []
    # --no-resume computes everything again, and still keeps what the file held
    before = ckpt.read_text()
    assert main([*ARGS, "--checkpoint", str(ckpt), "--no-resume"]) == 0
    assert len(ran) == n_units and ckpt.read_text().startswith(before)
    capsys.readouterr()


def test_python_checkpoint_of_another_certification_keeps_its_units(
        tmp_path: Path, count_units) -> None:
    mpc = load_config("mass_spring_damper", {"horizon": {"N": 3, "Ntilde": 2}}).run.controller()
    ckpt = tmp_path / "shared.ckpt"
    a = certify(mpc, mode="a-priori", simulate=False, execution=ExecutionOptions(checkpoint=ckpt))
    first = ckpt.read_text()
    b = certify(mpc, mode="a-priori", simulate=False, tolerance=1e-5,
                execution=ExecutionOptions(checkpoint=ckpt))
    assert ckpt.read_text().startswith(first) and len(_runs(ckpt)) == 2
    ran = count_units()
    again = certify(mpc, mode="a-priori", simulate=False,
                    execution=ExecutionOptions(checkpoint=ckpt))
    assert ran == []  # every unit of the first certification reused
    assert again["alpha_implicit"].value == a["alpha_implicit"].value
    assert b.evidence_details["units_done"] == b.evidence_details["units"]
