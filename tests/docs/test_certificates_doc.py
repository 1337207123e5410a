"""Every code block of docs/certificates.md runs (python in order, console commands exit 0)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from hcmpc.cli.main import main

DOC = Path(__file__).resolve().parents[2] / "docs" / "certificates.md"
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.DOTALL | re.MULTILINE)


def blocks(kind: str) -> list[str]:
    return [m.group(2) for m in BLOCK.finditer(DOC.read_text(encoding="utf-8"))
            if m.group(1) == kind]


@pytest.fixture(autouse=True)
def private_dirs(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)


def test_python_blocks_run():
    assert len(blocks("python")) >= 2
    for code in blocks("python"):
        exec(compile(code, str(DOC), "exec"), {})  # noqa: S102 - the doc's own code


def test_console_blocks_exit_0(capsys):
    commands = [line[2:] for code in blocks("console") for line in code.splitlines()
                if line.startswith("$ ")]
    assert commands
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "hcmpc" and main(argv[1:]) == 0, command
        capsys.readouterr()
