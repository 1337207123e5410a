"""hcmpc.execution.store: one append-only JSON-lines store, shared by runs."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import pytest

from hcmpc.exceptions import ConfigError
from hcmpc.execution import digests
from hcmpc.execution import store as store_module
from hcmpc.execution.store import FORMAT, Store


def _rec(key: str, **extra: object) -> dict:
    return {"key": key, "status": "done", **extra}


def test_a_torn_last_line_is_skipped_and_the_next_record_starts_a_new_line(
        tmp_path: Path) -> None:
    path = tmp_path / "s.jsonl"
    with Store(path, run="A") as store:
        store.append(_rec("a"))
    path.write_text(path.read_text() + '{"key": "b", "sta')  # a crash mid-write
    assert set(Store(path).load(run="A")) == {"a"}
    with Store(path, run="A") as store:
        store.append(_rec("c"))
    assert set(Store(path).load(run="A")) == {"a", "c"}
    assert all(json.loads(line) for line in path.read_text().splitlines()[:2])


def test_records_of_another_run_are_kept_and_not_reused(tmp_path: Path) -> None:
    path = tmp_path / "s.jsonl"
    with Store(path, run="A", header={"units": 2}) as store:
        store.append(_rec("u0", value=1))
        store.append(_rec("u1", value=1))
    before = path.read_text()
    head = json.loads(before.splitlines()[0])
    assert head == {"format": FORMAT, "run": "A", "units": 2}
    with Store(path, run="B") as store:
        store.append(_rec("u0", value=2))
    assert path.read_text().startswith(before)  # appended, never truncated
    assert {k: r["value"] for k, r in Store(path).load(run="A").items()} == {"u0": 1, "u1": 1}
    assert {k: r["value"] for k, r in Store(path).load(run="B").items()} == {"u0": 2}
    assert len(Store(path).load()) == 2  # every run: the last line of a key wins


def test_an_old_certify_checkpoint_reads_as_its_run(tmp_path: Path) -> None:
    path = tmp_path / "old.ckpt"
    signed = {**_rec("u0"), "mac": digests.sign(_rec("u0"), "K")}
    path.write_text(json.dumps({"format": "hcmpc-certify-checkpoint/1", "key": "K",
                                "units": 1}) + "\n" + json.dumps(signed) + "\n")
    assert set(Store(path).load(run="K")) == {"u0"} and Store(path).load(run="X") == {}


def test_an_unsigned_record_of_an_old_version_is_not_trusted(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "old.ckpt"
    path.write_text(json.dumps({"format": "hcmpc-certify-checkpoint/1", "key": "K",
                                "units": 1}) + "\n" + json.dumps(_rec("u0")) + "\n")
    with caplog.at_level(logging.WARNING, logger="hcmpc.execution.store"):
        assert Store(path).load(run="K") == {}
    assert "'u0' (its keyed digest does not verify" in caplog.text


def test_every_append_is_one_write_and_one_fsync(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "s.jsonl"
    writes, syncs = [], []
    digests.store_key()  # created before: its own write is not a record's
    real_write, real_fsync = os.write, os.fsync
    monkeypatch.setattr(store_module.os, "write",
                        lambda fd, data: writes.append(data) or real_write(fd, data))
    monkeypatch.setattr(store_module.os, "fsync", lambda fd: syncs.append(fd) or real_fsync(fd))
    with Store(path, run="A") as store:
        store.append(_rec("a"))  # with the header, in the same write
        store.append(_rec("b"))
    assert len(writes) == 2 and len(syncs) == 2
    assert writes[0].count(b"\n") == 2 and writes[1].count(b"\n") == 1


def test_a_device_is_written_through_and_not_read(tmp_path: Path) -> None:
    null = tmp_path / "null"
    null.symlink_to("/dev/null")
    with Store(null, run="A") as store:
        store.append(_rec("a"))
    assert Store(null).load() == {} and null.is_symlink()


def test_files_that_are_not_stores_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "notes.txt"
    other.write_text("my notes\n")
    with pytest.raises(ConfigError, match=r"^--checkpoint: .*is not a file of units"):
        Store(other, "--checkpoint", what="units").load()


def test_what_is_signed_is_what_is_read_back(tmp_path: Path) -> None:
    path = tmp_path / "s.jsonl"
    with Store(path, run="A") as store:  # tuples, integer keys out of string order
        store.append(_rec("a", pair=(1, 2), table={9: 1.5, 10: 0.1}))
    assert Store(path).load(run="A")["a"]["table"] == {"9": 1.5, "10": 0.1}


def test_a_record_moved_to_another_run_does_not_verify(tmp_path: Path) -> None:
    path = tmp_path / "s.jsonl"
    with Store(path, run="A") as store:
        store.append(_rec("a"))
    head, record = path.read_text().splitlines()
    path.write_text(head + "\n" + record + "\n" + head.replace('"A"', '"B"') + "\n" + record + "\n")
    assert set(Store(path).load(run="A")) == {"a"} and Store(path).load(run="B") == {}
