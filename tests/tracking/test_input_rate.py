"""The input-rate penalty ``[cost] S``: the state augmented with the previous input."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc.cli._simulate import run_closed_loop
from hcmpc.cli.main import main
from hcmpc.config import parse_config
from hcmpc.exceptions import ConfigError

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"


def msd(**cost: Any) -> dict[str, Any]:
    data = tomllib.loads(MSD.read_text())
    data["cost"].update(cost)
    data["target"] = {"x": [0.5, 0.0]}
    data["simulation"]["steps"] = 600
    return data


def largest_rate(inputs: np.ndarray, u_prev: float) -> float:
    return float(np.max(np.abs(np.diff(np.r_[u_prev, inputs[:, 0]]))))


def test_rate_weight_smooths_the_inputs_and_still_converges() -> None:
    smooth = parse_config(msd(S=[5.0], u_prev=[1.0]))
    plain = parse_config(msd())
    assert smooth.problem.nx == 3 and smooth.problem.coordinates.augmented
    assert np.allclose(smooth.simulation.x0, [0.4, -0.5, 0.0])  # (x0 - x_s, u_prev - u_s)
    res = run_closed_loop(smooth, smooth.run.controller())
    ref = run_closed_loop(plain, plain.run.controller())
    assert res.success and ref.success
    assert res.states.shape[1] == 2  # true states: the previous input is dropped
    assert np.linalg.norm(res.states[-1] - [0.5, 0.0]) <= res.tol
    assert largest_rate(res.inputs, 1.0) < 0.5 * largest_rate(ref.inputs, 1.0)


def test_zero_rate_weight_gives_the_plain_inputs() -> None:
    zero = parse_config(msd(S=[0.0]))
    plain = parse_config(msd())
    x = plain.simulation.x0
    a = zero.run.controller().solve(np.r_[x, 0.0])  # ipopt on the augmented problem
    b = plain.run.controller().solve(x)  # the QP
    assert a.success and b.success
    assert np.allclose(a.inputs, b.inputs, atol=1e-5)
    assert a.value == pytest.approx(b.value, rel=1e-6)


def test_certificate_report_says_it_is_for_the_augmented_system(tmp_path: Path,
                                                               capsys: Any) -> None:
    text = MSD.read_text().replace("R = 0.1", "R = 0.1\nS = [2.0]")
    path = tmp_path / "rate.toml"
    path.write_text(text)
    code = main(["certify", str(path), "--method", "estimate", "--samples", "4", "--json",
                 "--no-baseline"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out.get("findings")
    assert out["coordinates"]["system"] == "model, augmented"
    assert "augmented system z = (x, u_prev)" in out["coordinates"]["statement"]
    assert len(out["x0"]) == 3  # (x0, u_prev = 0): the augmented state


@pytest.mark.parametrize(("cost", "field", "match"), [
    ({"u_prev": [0.5]}, "cost.u_prev", "give cost.S too"),
    ({"S": [1.0, 2.0]}, "cost.S", "expected 1 weights"),
    ({"S": [-1.0]}, "cost.S[0]", ">= 0"),
    ({"S": [1.0], "u_prev": [0.5, 0.5]}, "cost.u_prev", "expected 1 entries"),
])
def test_bad_rate_settings_name_the_field(cost: dict[str, Any], field: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        parse_config(msd(**cost))
    assert err.value.field == field
