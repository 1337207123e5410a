"""Every code block of docs/invariant-sets.md runs (python, toml, console)."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest

from hcmpc.cli.main import main
from hcmpc.config import parse_config
from hcmpc.config._loader import builtin_configs

DOC = Path(__file__).resolve().parents[2] / "docs" / "invariant-sets.md"
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def blocks() -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(DOC.read_text(encoding="utf-8"))]


@pytest.fixture(autouse=True)
def private_dirs(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)


def test_every_block_has_a_runner() -> None:
    kinds = {kind for kind, _ in blocks()}
    assert kinds <= {"python", "toml", "console"}, kinds
    assert {"python", "toml", "console"} <= kinds


def test_python_blocks_run_in_order() -> None:
    namespace: dict = {}
    for kind, code in blocks():
        if kind == "python":
            exec(compile(code, str(DOC), "exec"), namespace)  # noqa: S102 - the doc's own code


def test_toml_block_is_the_shipped_example() -> None:
    (code,) = [code for kind, code in blocks() if kind == "toml"]
    data = tomllib.loads(code)
    shipped = tomllib.loads(builtin_configs()["double_integrator_invariant"].read_text())
    assert data == shipped
    assert parse_config(data).problem.X1.result.maximal


def test_console_blocks_exit_0(tmp_path, capsys) -> None:
    commands = [line[2:] for kind, code in blocks() if kind == "console"
                for line in code.splitlines() if line.startswith("$ ")]
    assert commands
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "hcmpc"
        assert main(argv[1:]) == 0, command
        captured = capsys.readouterr()
        assert "not control invariant" not in captured.err
    assert (tmp_path / "X1.toml").is_file() and (tmp_path / "invariant.png").is_file()
