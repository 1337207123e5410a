"""Issue 30, item 9: distributed faults are faults (skipped without dask.distributed).

A worker or the scheduler lost mid-certify gives one clear message, a non-zero exit and a
checkpoint holding the units that finished (never "not applicable" certificates for the lost
ones); the rerun computes only the rest. A scheduler that sends one byte at a time cannot
hold ``--scheduler`` past its stated timeout.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from hcmpc.execution import scheduler as scheduler_module
from hcmpc.execution import store as store_module

from .conftest import assert_clean

distributed = pytest.importorskip("distributed")

REAL_APPEND = store_module.Store.append
# split 2: 2 groups of ratios x 4 parts of X1 = 8 work units (the default ratios make 2 groups)
ARGS = ["certify", "mass_spring_damper", "--mode", "a-priori", "--N", "3", "--Ntilde", "2",
        "--steps", "1", "--split", "2"]


def _cluster(processes: bool):
    return distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=processes,
                                    dashboard_address=None, silence_logs=logging.ERROR)


def _lose_after(monkeypatch: pytest.MonkeyPatch, count: int, lose) -> None:
    """Call ``lose()`` once ``count`` finished units are in the checkpoint."""
    seen = [0]

    def append(self, record):
        REAL_APPEND(self, record)
        seen[0] += 1
        if seen[0] == count:
            lose()

    monkeypatch.setattr(store_module.Store, "append", append)


def _units(path: Path) -> list[str]:
    return [json.loads(line)["key"] for line in path.read_text().splitlines()
            if '"key"' in line]


@pytest.mark.parametrize("what", ["worker", "scheduler"])
def test_a_lost_worker_or_scheduler_is_a_fault_and_resumable(
        what: str, cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, count_units) -> None:
    ckpt = tmp_path / "run.ckpt"
    fresh = cli(*ARGS, "--json")
    assert_clean(fresh, [0])
    with _cluster(processes=what == "worker") as cluster:
        if what == "worker":
            with distributed.Client(cluster) as client:
                pids = list(client.run(os.getpid).values())
            _lose_after(monkeypatch, 2, lambda: [os.kill(p, signal.SIGKILL) for p in pids])
        else:
            _lose_after(monkeypatch, 2, cluster.close)
        start = time.monotonic()
        run = cli(*ARGS, "--scheduler", cluster.scheduler_address, "--checkpoint", str(ckpt))
    assert_clean(run, [1, 2])
    assert time.monotonic() - start < 60
    assert "not applicable" not in run.out and "certified" not in run.out
    errors = [line for line in run.err_lines if line.startswith("hcmpc: error:")]
    assert len(errors) == 1 and len(run.err_lines) <= 3, run.err
    assert "lost the work in flight" in errors[0] and "2 of 8 work units" in errors[0]
    assert len(_units(ckpt)) == 2
    monkeypatch.setattr(store_module.Store, "append", REAL_APPEND)
    ran = count_units()
    again = cli(*ARGS, "--json", "--checkpoint", str(ckpt))
    assert_clean(again, [0])
    assert len(ran) == 6 and not set(ran) & set(_units(ckpt)[:2])
    certs = lambda r: {k: (c["value"], c["status"])  # noqa: E731
                       for k, c in json.loads(r.out)["certificates"].items()}
    assert certs(again) == certs(fresh)


@pytest.fixture
def slow_sender():
    """A TCP server that answers every connection with one byte every 0.25 s."""
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            threading.Thread(target=drip, args=(conn,), daemon=True).start()

    def drip(conn: socket.socket) -> None:
        with conn:
            while not stop.is_set():
                try:
                    conn.sendall(b"\x00")
                except OSError:
                    return
                time.sleep(0.25)

    threading.Thread(target=serve, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    server.close()


def test_a_slow_sender_cannot_hold_the_connection_past_its_timeout(
        cli, slow_sender: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scheduler_module, "CONNECT_TIMEOUT_S", 2)
    start = time.monotonic()
    run = cli(*ARGS, "--scheduler", slow_sender)
    elapsed = time.monotonic() - start
    assert_clean(run, [2])
    assert elapsed < 8, elapsed  # 64 bytes at 0.25 s each would be 16 s
    assert "--scheduler" in run.err and "no answer within 2 s" in run.err, run.err


def test_a_sweep_that_loses_its_scheduler_keeps_its_rows_and_resumes(
        cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sweep = ["sweep", "scalar", "--N", "6:7", "--Ntilde", "2:3", "--no-certify", "--steps", "20",
             "--out", str(tmp_path / "rows.jsonl")]
    with _cluster(processes=False) as cluster:
        _lose_after(monkeypatch, 2, cluster.close)
        run = cli(*sweep, "--scheduler", cluster.scheduler_address)
    assert_clean(run, [1, 2])
    assert "lost the work in flight" in run.err and "2 of 4 rows had finished" in run.err, run.err
    rows = [json.loads(line) for line in (tmp_path / "rows.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["status"] != "error" for r in rows)
    monkeypatch.setattr(store_module.Store, "append", REAL_APPEND)
    again = cli(*sweep, "--json")
    assert_clean(again, [0])
    assert (json.loads(again.out)["computed"], json.loads(again.out)["reused"]) == (2, 2)
