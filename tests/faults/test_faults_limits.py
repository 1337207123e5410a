"""Issue 10, item 5 (bounded work) and the CLI side of item 4 (truthful labels)."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC, limits, simulate
from hcmpc.trajectory import Trajectory as _Trajectory
from hcmpc.examples import scalar
from hcmpc.exceptions import ConfigError

from .conftest import SCALAR, assert_clean


def _peak_mb(action) -> float:
    """Peak of Python-tracked allocations (numpy arrays included) while ``action`` runs [MB]."""
    tracemalloc.start()
    try:
        action()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def test_huge_horizon_is_refused_at_once(cli) -> None:
    runs = []
    # refused before the N^2 problem data exist (was: MemoryError after 27 s, gigabytes);
    # measured by what was allocated, not by the wall clock of a possibly busy machine
    assert _peak_mb(lambda: runs.append(cli("simulate", "scalar", "--N", "20000"))) < 100
    (run,) = runs
    assert_clean(run, [2])
    assert run.err_lines == [("hcmpc: error: --N: N = 20000 exceeds the limit of 5000 "
                             "predicted states; raise it with HCMPC_MAX_HORIZON=20000 if this is "
                             "intended (the problem data grows like N^2 for QPs)")]


def test_memory_limit_names_its_variable(cli, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", "10")
    run = cli("simulate", "scalar", "--N", "1000")
    assert_clean(run, [2])
    (line,) = run.err_lines
    assert "--N: N = 1000 needs about 61 MB for the condensed QP" in line
    assert "HCMPC_MAX_MEMORY_MB=10" in line and "raise it with HCMPC_MAX_MEMORY_MB" in line


def test_too_many_steps_are_refused(cli, monkeypatch: pytest.MonkeyPatch) -> None:
    run = cli("simulate", "scalar", "--steps", "100000000")
    assert_clean(run, [2])
    assert run.err_lines == [("hcmpc: error: --steps: 100000000 closed-loop steps exceed "
                             "the limit of 10000000; raise it with HCMPC_MAX_STEPS=100000000 if "
                             "this is intended (a run stops at convergence by default)")]
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", "1")
    run = cli("simulate", "scalar", "--steps", "1000000")
    assert_clean(run, [2])
    assert "--steps: 1000000 closed-loop steps need up to" in run.err


def test_raised_limit_and_convergence_stop(monkeypatch: pytest.MonkeyPatch) -> None:
    mpc = HCMPC(scalar.problem(5, 3))
    with pytest.raises(ConfigError, match="HCMPC_MAX_STEPS"):
        simulate(mpc, [5.0], 10**8)
    with limits.using(max_steps=10**8, max_memory_mb=10**6):
        run = simulate(mpc, [5.0], 10**8)  # stops at convergence: bounded work
    assert run.success and run.steps == run.converged_step < 200
    monkeypatch.setenv("HCMPC_MAX_STEPS", "many")
    with pytest.raises(ConfigError, match=r"HCMPC_MAX_STEPS: expected a positive integer, got "
                                          "'many'"):
        simulate(mpc, [5.0], 10)


def test_schedule_length_is_bounded(tmp_path: Path) -> None:
    from hcmpc.config import load_config

    text = SCALAR.replace("[horizon]\nN = 5\nNtilde = 3\n",
                          '[[schedule]]\nset = "X1"\nlength = 1000000000000\n')
    (tmp_path / "s.toml").write_text(text)
    def load() -> None:
        with pytest.raises(ConfigError,
                           match=r"^schedule: N = 1000000000000 exceeds the limit of 5000"):
            load_config(tmp_path / "s.toml")

    assert _peak_mb(load) < 50  # refused from the length, nothing of that size was built


def test_trajectory_storage_is_compact() -> None:
    traj = _Trajectory(np.zeros(2), 1, steps=10_000)
    assert traj.cap == 1024
    for k in range(5000):
        traj.append(np.full(2, k + 1.0), np.array([k]), k, k, 0.0, 1, 0.0)
    assert traj.cap == 8192 and traj.n == 5000  # grown by doubling, never above 2 n
    data = traj.arrays()
    assert data["states"].shape == (5001, 2) and data["states"][-1, 0] == 5000.0
    assert data["inputs"][:, 0].tolist() == list(range(5000))
    assert all(a.flags.c_contiguous and a.base is None for a in data.values())


def test_bench_rejects_unknown_backends(cli) -> None:
    run = cli("bench", "scalar", "--backends", "nosuch,daqp")
    assert_clean(run, [2])
    assert run.err_lines[0].startswith("hcmpc: error: bench.backends: unknown row names "
                                       "['nosuch']; choose from daqp,")


def test_raw_status_is_in_the_json(cli) -> None:
    run = cli("simulate", "scalar", "--steps", "3", "--json")
    assert_clean(run, [0])
    data = json.loads(run.out)
    assert data["raw_status"] and data["partial"] is False
    assert sum(c["count"] for c in data["raw_status_counts"]) == 3
    run = cli("sweep", "scalar", "--N", "5", "--Ntilde", "3", "--steps", "3", "--no-certify",
              "--json")
    assert_clean(run, [0])
    assert json.loads(run.out)["pairs"][0]["raw_status"]


def test_memory_limit_applies_without_the_no_stop_flag(cli, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 30, item 12: a run that never converges reached 506 MB under a 100 MB limit
    unless ``--no-stop-at-convergence`` was given (then: refused at a 490 MB estimate, 533 MB
    since the loop also keeps measured states, disturbances and violations). Now
    it stops cleanly where one more step would not fit, and keeps what it computed."""
    cfg = tmp_path / "still.toml"  # x+ = x: never converges
    cfg.write_text(SCALAR.replace("A = [[1.5]]", "A = [[1.0]]")
                   .replace("B = [[1.0]]", "B = [[0.0]]").replace("steps = 200", "steps = 200000"))
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", "50")
    out = tmp_path / "run.json"
    run = cli("simulate", str(cfg), "--json", "--out", str(out))
    assert_clean(run, [1])
    payload = json.loads(run.out)
    fit = int(50 / (limits.trajectory_mb(1, 1, 1) + limits.output_mb(1, 1, 1)))
    assert payload["status"] == "memory_limit" and payload["steps"] == fit < 200000
    assert json.loads(out.read_text())["steps"] == fit  # what it computed is kept
    assert "HCMPC_MAX_MEMORY_MB=50" in run.err and "stopped after" in run.err
    run = cli("simulate", str(cfg), "--json", "--no-stop-at-convergence")
    assert_clean(run, [2])  # every step would run: refused before the first
    assert "200000 closed-loop steps need up to 533 MB to store and write as JSON" in run.err
    mpc = HCMPC(scalar.problem(5, 3))  # from Python, when the run is to be written too
    with limits.using(max_memory_mb=50):
        assert simulate(mpc, [5.0], 200_000, output=True).success  # converges first
        res = simulate(HCMPC(scalar.problem(5, 3)), [5.0], 200_000, output=True,
                       plant=lambda x, u: x)  # a plant that never moves: never converges
    assert res.status == "memory_limit" and res.steps == fit


@pytest.mark.parametrize("text", ["inf", "Infinity", " inf "])
def test_an_infinite_memory_limit_is_no_limit(text: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", text)
    budget, how = limits.memory_budget_mb()
    assert budget is None and "no limit" in how
    limits.check_steps(10**7, 50, 50, output=True)  # nothing refused for memory
    limits.check_horizon(5000, 20, 20, dense=True)


@pytest.mark.parametrize("text", ["nan", "-inf", "0", "-5", "lots"])
def test_a_bad_memory_limit_is_named(text: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", text)
    with pytest.raises(ConfigError, match=r"^HCMPC_MAX_MEMORY_MB: expected a positive number "
                                          r"\(or inf: no memory limit\)"):
        limits.current()
