"""Helpers of the fault tests (issue 10): the CLI in-process and as a child process.

Every test uses a private, empty compile cache (``HCMPC_CACHE_DIR``) and a
temporary working folder, so nothing is read from or left in the user's.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

from hcmpc.cli.main import main

#: the scalar example with a short horizon (fast on every backend)
SCALAR = """
[model]
kind = "linear"
A = [[1.5]]
B = [[1.0]]
[cost]
Q = [[1.0]]
R = [[16.0]]
[inputs]
lower = [-5.0]
upper = [5.0]
[sets.X1]
lower = [-5.0]
upper = [5.0]
[sets.X2]
lower = [-15.0]
upper = [15.0]
[horizon]
N = 5
Ntilde = 3
[simulation]
x0 = [5.0]
steps = 200
"""


@dataclass
class Run:
    code: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]


def assert_clean(run: Run, codes: Sequence[int]) -> None:
    """Exit code among ``codes``, never a signal, and no traceback."""
    assert run.code in codes, (run.code, run.err)
    assert "Traceback" not in run.err and "Traceback" not in run.out, run.err


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(path))
    return path


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """``cli(*args)``: run ``hcmpc`` in-process in a temporary folder."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)

    def run(*args: str) -> Run:
        code = main(list(args))
        captured = capsys.readouterr()
        return Run(code, captured.out, captured.err)

    return run


def scalar_config(folder: Path, extra: str = "", name: str = "scalar.toml") -> Path:
    path = folder / name
    path.write_text(SCALAR + extra)
    return path


#: a child Python that runs ``hcmpc`` and creates MARKER once the controller has solved
#: AFTER times, then waits there (so a test signals it mid-run, not while it is importing
#: or after it has finished)
CHILD = """
import os, sys, time
from hcmpc.controller import HCMPC
marker, after = sys.argv[1], int(sys.argv[2])
orig = HCMPC.solve
count = [0]
def solve(self, *args, **kwargs):
    count[0] += 1
    if count[0] == after:
        open(marker, "w").close()
        time.sleep(60)
    return orig(self, *args, **kwargs)
HCMPC.solve = solve
from hcmpc.cli.main import main
sys.exit(main(sys.argv[3:]))
"""


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    env.update(extra or {})
    return env


def run_child(args: Sequence[str], cwd: Path, env: dict[str, str] | None = None,
              timeout: float = 120.0) -> Run:
    """``hcmpc ARGS`` as a child process (exit codes and signals as a user sees them)."""
    proc = subprocess.run([sys.executable, "-m", "hcmpc.cli", *args], check=False, cwd=cwd,
                          env=child_env(env), capture_output=True, text=True, timeout=timeout)
    return Run(proc.returncode, proc.stdout, proc.stderr)


def interrupt_child(args: Sequence[str], cwd: Path, sig: int = signal.SIGINT, after: int = 20,
                    env: dict[str, str] | None = None, timeout: float = 120.0) -> Run:
    """Run ``hcmpc ARGS`` and send ``sig`` once ``after`` solves have been made."""
    marker = cwd / ".solved"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(marker), str(after), *args],
                            cwd=cwd, env=child_env(env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    while not marker.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            out, err = proc.communicate(timeout=10)
            proc.kill()
            raise AssertionError(f"the run ended before it was signalled: {proc.returncode}\n{err}")
        time.sleep(0.05)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=timeout)
    return Run(proc.returncode, out, err)
