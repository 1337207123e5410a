"""Issue 20, item 4: nothing computed is lost (second signal, unwritable or full sweep stores)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hcmpc.cli import _output
from hcmpc.sweep import store as store_module

from .conftest import assert_clean, child_env

V0 = 409.8377281947

#: a child ``hcmpc`` that creates MARKER1 after AFTER solves (then waits) and MARKER2 when
#: it starts writing its JSON (then takes two seconds to write it)
CHILD = """
import sys, time
from hcmpc.controller import HCMPC
from hcmpc.cli import _output
first, second, after = sys.argv[1], sys.argv[2], int(sys.argv[3])
orig_solve, orig_write = HCMPC.solve, _output.write_json
count = [0]
def solve(self, *args, **kwargs):
    count[0] += 1
    if count[0] == after:
        open(first, "w").close()
        time.sleep(60)
    return orig_solve(self, *args, **kwargs)
def write_json(path, payload):
    open(second, "w").close()
    time.sleep(2)
    return orig_write(path, payload)
HCMPC.solve = solve
_output.write_json = write_json
from hcmpc.cli.main import main
sys.exit(main(sys.argv[4:]))
"""


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"the child ended or hung before {path.name}: "
                                 f"{proc.communicate(timeout=10)}")
        time.sleep(0.02)


def test_second_sigint_while_the_partial_result_is_written(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    first, second = tmp_path / ".solved", tmp_path / ".writing"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(first), str(second), "30", "simulate", "scalar",
         "--steps", "100000", "--no-stop-at-convergence", "--out", str(out)],
        cwd=tmp_path, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(first, proc)
    proc.send_signal(signal.SIGINT)
    _wait_for(second, proc)
    proc.send_signal(signal.SIGINT)  # the user presses Ctrl-C again while the file is written
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    data = json.loads(out.read_text())
    assert data["partial"] is True and data["steps"] >= 29
    assert data["value_initial"] == pytest.approx(V0)
    assert "V_5^3(x0)" in stdout  # the summary was printed too
    assert "interrupted by SIGINT: partial data" in stderr


def _sweep(cli, out: Path, *extra: str):
    return cli("sweep", "scalar", "--N", "5,6,7", "--Ntilde", "3", "--steps", "5",
               "--no-certify", "--workers", "1", "--out", str(out), *extra)


def _fallback_of(err: str) -> Path:
    return Path(err.split("go to ")[1].split(" instead")[0])


def test_sweep_with_a_read_only_store_prints_its_rows_and_names_the_fallback(
        cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / "ro"
    real_open = store_module.SweepStore._open

    def refuse(self):
        if self.path.resolve().is_relative_to(folder.resolve()):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real_open(self)

    monkeypatch.setattr(store_module.SweepStore, "_open", refuse)
    run = _sweep(cli, folder / "rows.jsonl")
    assert_clean(run, [0])
    table = [line.split() for line in run.out.splitlines()]
    assert [row[:3] for row in table[1:4]] == [["5", "3", "completed"], ["6", "3", "completed"],
                                              ["7", "3", "completed"]]
    assert "Read-only file system" in run.err
    fallback = _fallback_of(run.err)
    rows = [json.loads(line) for line in fallback.read_text().splitlines()]
    assert [r["N"] for r in rows] == [5, 6, 7]
    assert rows[0]["value_initial"] == pytest.approx(V0)
    assert f"3 completed rows written to {fallback}" not in run.err  # not interrupted
    fallback.unlink()


def test_disk_full_mid_sweep_never_leaves_a_cut_store_line(
        cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "rows.jsonl"
    real_write = os.write
    rows_written = [0]

    def write(fd: int, data: bytes) -> int:
        try:
            mine = os.readlink(f"/proc/self/fd/{fd}") == str(out)
        except OSError:
            mine = False
        if mine:
            rows_written[0] += 1
            if rows_written[0] == 2:  # the second row: half of it, then the disk is full
                real_write(fd, data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)
    run = _sweep(cli, out)
    monkeypatch.undo()
    assert_clean(run, [0])
    lines = out.read_text().split("\n")
    assert lines[-1] == "" and [json.loads(line)["N"] for line in lines[:-1]] == [5]
    fallback = _fallback_of(run.err)
    assert [json.loads(line)["N"] for line in fallback.read_text().splitlines()] == [6, 7]
    assert "No space left on device" in run.err and len(run.err_lines) >= 1
    assert sum(line.split()[:1] in (["6"], ["7"]) for line in run.out.splitlines()) == 2
    fallback.unlink()


def test_certify_out_read_only_writes_the_fallback_file(
        cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / "ro"
    real = _output.atomic_write_text

    def write(path, text, mode=None):
        if Path(path).resolve().is_relative_to(folder.resolve()):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real(path, text, mode)

    monkeypatch.setattr(_output, "atomic_write_text", write)
    run = cli("certify", "scalar", "--steps", "5", "--out", str(folder / "c.json"))
    assert_clean(run, [0])
    assert "certificates:" in run.out
    (line,) = [x for x in run.err_lines if "cannot write" in x]
    assert line.startswith("hcmpc: warning: cannot write") and "Read-only file system" in line
    saved = Path(line.split("was written to ")[1].split(" instead")[0])
    assert json.loads(saved.read_text())["command"] == "certify"
    saved.unlink()


def test_second_sigint_while_reproduce_marks_its_folder(cli, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from hcmpc import reproduce

    def runner(out_dir: Path, fast: bool, progress) -> dict:
        raise KeyboardInterrupt  # the first Ctrl-C

    real_write = reproduce.write_json

    def write_json(path, payload):
        os.kill(os.getpid(), signal.SIGINT)  # the second one, while results.json is written
        time.sleep(0.1)
        return real_write(path, payload)

    monkeypatch.setattr(reproduce, "_runner", lambda name: runner)
    monkeypatch.setattr(reproduce, "write_json", write_json)
    out = tmp_path / "rep"
    run = cli("reproduce", "scalar", "--out", str(out))
    assert_clean(run, [130])
    assert json.loads((out / "results.json").read_text())["partial"] is True
    assert "interrupted" in (out / "report.md").read_text()
    assert run.err_lines[-1] == f"hcmpc: interrupted by SIGINT; partial results in {out}"
