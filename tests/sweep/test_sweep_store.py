"""The JSON-lines row store: appends, torn lines, files that are not stores."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.execution import digests
from hcmpc.sweep import SweepStore


def _row(key: str, **extra: object) -> dict:
    return {"key": key, "N": 5, "Ntilde": 3, "status": "completed", **extra}


def _signed(key: str) -> dict:
    row = _row(key)
    return {**row, "mac": digests.sign(row, None)}


def test_append_and_load(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "rows.jsonl"
    assert SweepStore(path).load() == {}
    with SweepStore(path) as store:
        store.append(_row("a"))
        store.append(_row("b", status="error"))
        store.append(_row("a", value=2.0))  # the last line of a key wins
    rows = SweepStore(path).load()
    assert set(rows) == {"a", "b"} and rows["a"]["value"] == 2.0
    assert path.read_text().count("\n") == 3
    assert all(line.startswith('{"key":') for line in path.read_text().splitlines())


def test_a_torn_last_line_is_skipped_and_the_next_row_starts_a_new_line(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "rows.jsonl"
    path.write_text(json.dumps(_signed("a")) + "\n" + '{"key": "b", "N": 5, "Nti')  # crash mid-write
    with caplog.at_level(logging.WARNING, logger="hcmpc.sweep.store"):
        assert set(SweepStore(path).load()) == {"a"}
    assert "1 incomplete line(s) skipped" in caplog.text
    with SweepStore(path) as store:
        store.append(_row("c"))
    assert set(SweepStore(path).load()) == {"a", "c"}
    # a crash during the very first write leaves only a torn line: still a store
    first = tmp_path / "first.jsonl"
    first.write_text('{"key": "x", "N"')
    assert SweepStore(first).load() == {}


def test_files_that_are_not_stores_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "notes.txt"
    other.write_text("my notes\nmore notes\n")
    with pytest.raises(ConfigError, match=r"^--out: .*notes.txt' is not a file of sweep rows"):
        SweepStore(other, "--out").load()
    one_line = tmp_path / "config.toml"
    one_line.write_text("[model]")
    with pytest.raises(ConfigError, match="is not a file of sweep rows"):
        SweepStore(one_line).load()
    with pytest.raises(ConfigError, match="is a directory"):
        SweepStore(tmp_path).load()


def test_unwritable_store_names_the_file(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises((HCMPCError, OSError)):
        SweepStore(blocker / "rows.jsonl").append(_row("a"))
