"""The omega floor needs X1 ⊆ X2 for every row of X2, CBF rows included (issue 30, item 5).

The held-out instance ``cbf_tail.toml``: X2 = a box and a CBF condition that X1 (a box)
lacks. The structural argument does not apply, and indeed the implicit omega is below 0 on
the part ``x_0 >= 0`` of X1. A run stopped early, from a checkpoint holding the unit of the
other part (where the ratio is >= 0) and one more, must not certify ``omega_implicit = 0``;
no report states a lower bound above the closed-loop J.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcmpc.certificates.formulas.structural import omega_floor, omega_floor_why
from hcmpc.cli.main import main
from hcmpc.config import load_config
from hcmpc.execution import digests

CONFIG = Path(__file__).with_name("cbf_tail.toml")
ARGS = ["certify", str(CONFIG), "--mode", "a-priori", "--split", "1", "--json"]


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    digests.forget_keys()
    yield
    digests.forget_keys()


def _report(capsys: pytest.CaptureFixture[str], *extra: str) -> dict:
    main([*ARGS, *extra])
    return json.loads(capsys.readouterr().out)


def _no_lower_bound_above_j(report: dict) -> None:
    b = report["bounds"]
    J, lower = b["closed_loop_cost"], b["lower"]
    assert J is not None and not b["closed_loop_truncated"]
    assert lower is None or lower <= J * (1 + 1e-9), (lower, J)


def test_no_floor_when_x2_has_a_cbf_part_x1_lacks() -> None:
    problem = load_config(CONFIG).run.controller().problem
    floor, why = omega_floor_why(problem)
    assert floor == "" == omega_floor(problem) and "CBF row" in why


def test_a_full_run_states_no_lower_bound_above_j(capsys: pytest.CaptureFixture[str]) -> None:
    report = _report(capsys)
    omega = report["certificates"]["omega_implicit"]
    assert omega["value"] < 0 and omega["status"] != "certified"
    _no_lower_bound_above_j(report)


def test_a_run_stopped_early_does_not_certify_omega_zero(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = tmp_path / "run.ckpt"
    _report(capsys, "--checkpoint", str(ckpt))
    items = [json.loads(line) for line in ckpt.read_text().splitlines()]
    omega_units = [i for i in items if "implicit_omega" in i.get("sides", {})]
    kept = min(omega_units, key=lambda i: -i["sides"]["implicit_omega"]["inf"][0])
    assert kept["sides"]["implicit_omega"]["inf"][0] >= 0.0  # the part where the ratio is >= 0
    other = next(i for i in items if "key" in i and i not in omega_units)
    ckpt.write_text("".join(json.dumps(i) + "\n" for i in (items[0], kept, other)))
    report = _report(capsys, "--checkpoint", str(ckpt), "--time-limit", "0.001")
    assert report["evidence"]["units_done"] == 2
    omega = report["certificates"]["omega_implicit"]
    assert not (omega["status"] == "certified" and omega["value"] == 0.0), omega
    assert omega["status"] != "certified"
    _no_lower_bound_above_j(report)
