"""``hcmpc certify`` and ``hcmpc sweep`` take the execution flags from one declaration."""

from __future__ import annotations

import re

import pytest

from hcmpc.cli.main import main


def _help(command: str, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    return capsys.readouterr().out


def _flag_help(text: str, flag: str) -> str:
    """The help of ``flag`` in an argparse help page, on one line."""
    match = re.search(rf"^  {re.escape(flag)}( [A-Z]+)?\s+(.*?)(?=^  -|\Z)", text,
                      re.MULTILINE | re.DOTALL)
    assert match, flag
    return " ".join(match.group(0).split())


def test_certify_and_sweep_show_the_same_execution_flags(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "100")
    certify, sweep = _help("certify", capsys), _help("sweep", capsys)
    for flag in ("--workers", "--scheduler", "--no-resume"):
        assert _flag_help(certify, flag) == _flag_help(sweep, flag), flag
    assert "(default: 1)" in _flag_help(sweep, "--workers")
    assert "--checkpoint" in certify and "--checkpoint" not in sweep
    assert "--resume " not in certify
