"""A piecewise-constant setpoint schedule: ``[[target.switch]]`` and ``simulate_schedule``."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc import HCMPC
from hcmpc.certificates import certify
from hcmpc.cli.main import main
from hcmpc.config import load_config, parse_config
from hcmpc.exceptions import ConfigError
from hcmpc.tracking import simulate_schedule, track

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"
SCHEDULE = """
[target]
x = [0.5, 0.0]

[[target.switch]]
step = 150
x = [-0.3, 0.0]
"""


def schedule_config(tmp_path: Path, extra: str = SCHEDULE, steps: int = 400) -> Path:
    path = tmp_path / "schedule.toml"
    path.write_text(MSD.read_text().replace("steps = 300", f"steps = {steps}") + extra)
    return path


def test_simulate_switches_targets_and_remakes_the_certificate(tmp_path: Path,
                                                               capsys: Any) -> None:
    code = main(["simulate", str(schedule_config(tmp_path)), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["status"] == "completed"
    first, second = out["segments"]
    assert (first["start"], first["steps"], second["start"]) == (0, 150, 150)
    states = np.asarray(out["states"])
    assert len(states) == 1 + first["steps"] + second["steps"]
    assert np.linalg.norm(states[150] - [0.5, 0.0]) < 1e-4  # held the first target
    assert np.linalg.norm(states[-1] - [-0.3, 0.0]) <= out["tol"]  # then reached the second
    assert np.allclose(second["u_s"], [-0.6])
    # the second segment's certificate is the problem about the second target, from the
    # state the first segment ended at, certified anew
    cert = second["certificates"]
    assert cert["coordinates"]["x_s"] == [-0.3, 0.0]
    assert np.allclose(cert["x0"], states[150] - [-0.3, 0.0])
    base = load_config(MSD).problem
    again = certify(HCMPC(track(base, [-0.3, 0.0])), x0=cert["x0"])
    for name in ("omega_implicit", "alpha_implicit"):
        assert cert["certificates"][name]["status"] == again[name].status
        assert cert["certificates"][name]["value"] == pytest.approx(again[name].value, rel=1e-9)
    assert first["certificates"]["coordinates"]["x_s"] == [0.5, 0.0]
    assert out["closed_loop_cost"] == pytest.approx(first["closed_loop_cost"]
                                                    + second["closed_loop_cost"])


def test_summary_lists_the_segments(tmp_path: Path, capsys: Any) -> None:
    assert main(["simulate", str(schedule_config(tmp_path))]) == 0
    text = capsys.readouterr().out
    assert "segment from step 0     target [0.5, 0.0]" in text
    assert "segment from step 150   target [-0.3, 0.0]" in text


@pytest.mark.parametrize(("extra", "field", "match"), [
    (SCHEDULE + "\n[[target.switch]]\nstep = 100\nx = [0.1, 0.0]\n", "target.switch[1].step",
     "expected a step after 150"),
    (SCHEDULE.replace("[-0.3, 0.0]", "[1.5, 0.0]"), "target.switch[0].x", "outside X1"),
    (SCHEDULE.replace("[-0.3, 0.0]", "[-0.3, 0.2]"), "target.switch[0].x", "not reachable"),
    (SCHEDULE.replace("step = 150\n", ""), "target.switch[0].step", "a value is required"),
    (SCHEDULE.replace("step = 150", "step = 0"), "target.switch[0].step", ">= 1"),
])
def test_bad_switches_name_the_field(tmp_path: Path, extra: str, field: str,
                                     match: str) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        load_config(schedule_config(tmp_path, extra))
    assert err.value.field == field


def test_a_switch_after_the_run_is_refused(tmp_path: Path, capsys: Any) -> None:
    assert main(["simulate", str(schedule_config(tmp_path, steps=100))]) == 2
    assert "target.switch: the last switch (step 150) is not before the end" in \
        capsys.readouterr().err


def test_python_schedule_with_an_input_rate_keeps_the_last_input() -> None:
    base = load_config(MSD).problem
    targets = [(0, [0.5, 0.0], None), (150, [-0.3, 0.0], None)]
    run = simulate_schedule(base, targets, [0.9, -0.5], 800, u_prev=[1.0], S=[5.0])
    plain = simulate_schedule(base, targets, [0.9, -0.5], 800)
    assert run.success and [s.start for s in run.segments] == [0, 150]
    assert all(s.problem.coordinates.augmented for s in run.segments)
    steps = np.abs(np.diff(np.r_[1.0, run.inputs[:, 0]]))
    jumps = np.abs(np.diff(np.r_[1.0, plain.inputs[:, 0]]))
    # the largest change is at the switch; the rate term (u_prev carried over) cuts it 9-fold
    assert steps.argmax() == jumps.argmax() == 150
    assert steps[150] < 0.2 * jumps[150] and steps[:150].max() < 0.05
    assert run.segments[-1].result.converged_step is not None
    assert np.linalg.norm(run.states[-1] - [-0.3, 0.0]) <= 1e-6
    combined = run.combined()
    assert combined.states.shape == run.states.shape and combined.success


def test_schedule_needs_the_two_horizon_form() -> None:
    data = tomllib.loads((ROOT / "examples" / "scalar_schedule.toml").read_text())
    data["target"] = {"switch": [{"step": 3, "x": [0.5]}]}
    with pytest.raises(ConfigError, match="K-segment") as err:
        parse_config(data)
    assert err.value.field == "target"


def test_an_interrupt_keeps_the_run_so_far_in_true_coordinates(
        tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from hcmpc.controller import HCMPC as Controller

    real, calls = Controller.solve, []

    def solve(self: Any, *args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 170:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Controller, "solve", solve)
    data = interrupted_run(tmp_path, capsys, "\n[target]\nx = [0.5, 0.0]\n")
    states = np.asarray(data["states"])
    assert np.allclose(states[0], [0.9, -0.5])  # the true x0, not x0 - x_s
    assert len(states) == 170 and np.linalg.norm(states[-1] - [0.5, 0.0]) < 1e-3


def test_an_interrupt_in_a_later_segment_keeps_every_segment(
        tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import signal

    from hcmpc.interrupts import Interrupted
    from hcmpc.tracking import schedule

    real, calls = schedule.simulate_tracking, []

    def simulate_tracking(mpc: Any, x: Any, steps: int, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:  # ten steps into the second segment, then Ctrl-C
            raise Interrupted(signal.SIGINT, partial=real(mpc, x, 10, **kwargs))
        return real(mpc, x, steps, **kwargs)

    monkeypatch.setattr(schedule, "simulate_tracking", simulate_tracking)
    data = interrupted_run(tmp_path, capsys, SCHEDULE)
    states = np.asarray(data["states"])
    assert len(states) == 1 + 150 + 10 and np.allclose(states[0], [0.9, -0.5])
    assert np.linalg.norm(states[150] - [0.5, 0.0]) < 1e-4  # true coordinates throughout
    assert np.linalg.norm(states[-1] - [0.5, 0.0]) > 1e-2  # on the way to the second target


def interrupted_run(tmp_path: Path, capsys: Any, extra: str) -> dict[str, Any]:
    out = tmp_path / "out.json"
    code = main(["simulate", str(schedule_config(tmp_path, extra)), "--out", str(out),
                 "--no-stop-at-convergence"])
    capsys.readouterr()
    data = json.loads(out.read_text())
    assert code == 130 and data["partial"] is True
    return data
