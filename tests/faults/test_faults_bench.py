"""Issue 20, item 5: limits cover the output; ``bench`` obeys them and keeps partial results."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from .conftest import assert_clean, child_env

#: a child ``hcmpc`` whose hcmpc controllers create MARKER at their AFTER-th step, then wait
CHILD = """
import sys, time
from hcmpc.bench import _controllers
marker, after = sys.argv[1], int(sys.argv[2])
orig = _controllers.HcmpcController.step
count = [0]
def step(self, x):
    count[0] += 1
    if count[0] == after:
        open(marker, "w").close()
        time.sleep(60)
    return orig(self, x)
_controllers.HcmpcController.step = step
from hcmpc.cli.main import main
sys.exit(main(sys.argv[3:]))
"""


def test_memory_estimate_includes_the_json_output(cli, monkeypatch) -> None:
    from hcmpc import limits

    steps = 200_000  # its trajectory needs ~21 MB, writing its JSON ~230 MB (issue 20)
    assert limits.trajectory_mb(steps, 1, 1) < 50 < limits.output_mb(steps, 1, 1)
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", "100")
    run = cli("simulate", "scalar", "--steps", str(steps), "--no-stop-at-convergence",
              "--out", "r.json")
    assert_clean(run, [2])
    assert run.err_lines == [run.err_lines[0]]
    assert run.err.startswith(f"hcmpc: error: --steps: {steps} closed-loop steps need up to")
    assert "to store and write as JSON" in run.err and not Path("r.json").exists()


def test_bench_obeys_the_step_limit(cli) -> None:
    run = cli("bench", "scalar", "--steps", "1000000000")
    assert_clean(run, [2])
    assert run.err_lines == [run.err_lines[0]] and "HCMPC_MAX_STEPS" in run.err
    assert run.err.startswith("hcmpc: error: --steps: 1000000000 closed-loop steps exceed")


def test_bench_obeys_the_memory_limit(cli, monkeypatch) -> None:
    monkeypatch.setenv("HCMPC_MAX_MEMORY_MB", "1")
    run = cli("bench", "scalar", "--steps", "1000000")
    assert_clean(run, [2])
    assert "HCMPC_MAX_MEMORY_MB" in run.err and len(run.err_lines) == 1


def test_sigint_during_bench_keeps_the_completed_closed_loops(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    marker = tmp_path / ".stepped"
    # daqp first, then osqp: stop in osqp's first closed loop (steps 31-60 of the controllers)
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(marker), "45", "bench", "scalar", "--steps", "30",
         "--repeat", "1", "--backends", "daqp,osqp", "--out", str(out)],
        cwd=tmp_path, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180
    while not marker.exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    data = json.loads(out.read_text())
    assert data["partial"] is True and data["interrupted_by"] == "SIGINT"
    rows = data["result"]["results"]
    assert rows["hcmpc-daqp"]["steps"] == 30 and rows["hcmpc-daqp"]["median_ms"] > 0
    assert "interrupted by SIGINT: partial benchmark written to" in stderr
    assert "hcmpc-daqp" in stdout
