"""Helpers of the sweep tests (issue 12): a private kernel cache, the CLI in-process and as a child."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

from hcmpc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
SCALAR = ROOT / "examples" / "scalar.toml"


@dataclass
class Run:
    code: int
    out: str
    err: str

    @property
    def json(self) -> dict:
        return json.loads(self.out)


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(path))
    return path


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """``cli(*args)``: ``hcmpc`` in-process, in a fresh working folder."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)

    def run(*args: str) -> Run:
        code = main(list(args))
        captured = capsys.readouterr()
        return Run(code, captured.out, captured.err)

    return run


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return env


def hcmpc_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "hcmpc.cli", *args]


def run_child(args: Sequence[str], cwd: Path, timeout: float = 300.0) -> Run:
    proc = subprocess.run(hcmpc_command(*args), cwd=cwd, env=child_env(), capture_output=True,
                          text=True, timeout=timeout, check=False)
    return Run(proc.returncode, proc.stdout, proc.stderr)


def lines(path: Path) -> list[dict]:
    """The complete rows of a JSON-lines store."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
