"""Killing a sweep halfway and rerunning it computes only the missing rows (issue 12).

The sweeps run as child processes on a local pool of two workers; the signal
goes to the main process only, as from ``kill PID`` (a Ctrl-C reaches the
workers too, which ignore it).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from .conftest import child_env, hcmpc_command, lines, run_child

#: 12 a priori scalar pairs (each about 0.3-1 s) on two workers
ARGS = ["sweep", "scalar", "--N", "6:9", "--Ntilde", "2:4", "--mode", "a-priori", "--workers",
        "2", "--out", "rows.jsonl"]
TOTAL = 12


def _wait_for_rows(path: Path, proc: subprocess.Popen, count: int, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists() or path.read_text().count("\n") < count:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"the sweep ended (or stalled) before {count} rows: "
                                 f"{proc.communicate()[1]}")
        time.sleep(0.05)


def _no_workers_left(pids: set[int]) -> None:
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{pid}").exists() for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = [pid for pid in pids if Path(f"/proc/{pid}").exists()
             and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()]
    assert not alive, f"worker processes left running: {alive}"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_kill_halfway_then_rerun_computes_only_the_missing_rows(sig: int, tmp_path: Path) -> None:
    store = tmp_path / "rows.jsonl"
    proc = subprocess.Popen(hcmpc_command(*ARGS), cwd=tmp_path, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(store, proc, 3)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err, err
    kept = lines(store)
    assert 3 <= len(kept) < TOTAL, "the sweep was not stopped halfway"
    assert f"interrupted by {signal.Signals(sig).name}: {len(kept)} completed rows written to " \
           "rows.jsonl" in err
    _no_workers_left({int(r["worker"].split(":")[1]) for r in kept})

    rerun = run_child([*ARGS, "--json"], cwd=tmp_path)
    assert rerun.code == 0, rerun.err
    data = json.loads(rerun.out)
    assert (data["computed"], data["reused"]) == (TOTAL - len(kept), len(kept))
    assert f"{len(kept)} of {TOTAL} rows already in rows.jsonl" in rerun.err
    rows = lines(store)
    assert len(rows) == TOTAL and len({r["key"] for r in rows}) == TOTAL
    assert rows[: len(kept)] == kept  # finished rows are never rewritten
    assert sorted((p["N"], p["Ntilde"]) for p in data["pairs"]) == sorted(
        (r["N"], r["Ntilde"]) for r in rows)


def test_a_lost_worker_costs_only_its_row(tmp_path: Path) -> None:
    store = tmp_path / "rows.jsonl"
    proc = subprocess.Popen(hcmpc_command(*ARGS, "--json"), cwd=tmp_path, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(store, proc, 1)
    victim = int(lines(store)[0]["worker"].split(":")[1])
    os.kill(victim, signal.SIGKILL)  # as the out-of-memory killer would
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    data = json.loads(out)
    assert data["computed"] == TOTAL and all(p["status"] == "completed" for p in data["pairs"])
    assert victim not in {int(r["worker"].split(":")[1]) for r in lines(store)[2:]}
