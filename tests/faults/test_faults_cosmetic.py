"""Issue 20, cosmetic items: messages that say what happened, cache entries refused alike."""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
from pathlib import Path

import pytest

from hcmpc import cache

from .conftest import assert_clean, interrupt_child


def test_interrupted_summary_names_no_step_none(tmp_path: Path) -> None:
    run = interrupt_child(["simulate", "scalar", "--steps", "100000", "--no-stop-at-convergence"],
                          cwd=tmp_path, sig=signal.SIGINT, after=20)
    assert_clean(run, [130])
    assert "step None" not in run.out
    assert "interrupted after 19 steps" in run.out


def test_keyboard_interrupt_in_user_code_says_interrupted(cli, monkeypatch) -> None:
    from hcmpc.cli import _flags

    def plain_interrupt(*args, **kwargs):
        raise KeyboardInterrupt  # as a config's module raises it while loading: no message

    monkeypatch.setattr(_flags, "load", plain_interrupt)
    run = cli("simulate", "scalar", "--steps", "5")
    assert_clean(run, [130])
    assert run.err_lines == ["hcmpc: interrupted"]


def test_world_writable_json_entry_is_refused(caplog: pytest.LogCaptureFixture) -> None:
    path = cache.store_json("probe", "k1", {"value": 1})
    assert cache.load_json("probe", "k1") == {"value": 1}
    os.chmod(path, 0o666)
    with caplog.at_level(logging.WARNING, logger="hcmpc.cache"):
        assert cache.load_json("probe", "k1") is None
    assert any("is writable by other users (mode 666)" in r.getMessage() for r in caplog.records)
    os.chmod(path, 0o600)
    assert cache.load_json("probe", "k1") == {"value": 1}


def test_linked_json_entry_is_refused(tmp_path: Path) -> None:
    path = cache.store_json("probe", "k2", {"value": 2})
    elsewhere = tmp_path / "planted.json"
    shutil.copy(path, elsewhere)
    record = json.loads(elsewhere.read_text())
    assert record["payload"] == {"value": 2}
    path.unlink()
    path.symlink_to(elsewhere)
    assert cache.load_json("probe", "k2") is None


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_read_only_cache_with_a_bad_library_gives_one_warning(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    import errno

    import casadi as ca

    from hcmpc import compilation as _compile
    from hcmpc.solvers import codegen

    x = ca.SX.sym("x")
    source = codegen.generate_source([ca.Function("hc_probe", [x], [2 * x])], "hcmpc_probe")
    lib = codegen.compile_library(source, "hcmpc_probe", ("-O0",))
    assert lib is not None
    os.chmod(lib.path, 0o622)  # group- and other-writable: not to be loaded

    def read_only(path):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(_compile, "_discard", read_only)
    with caplog.at_level(logging.WARNING, logger="hcmpc.solvers.codegen"):
        assert codegen.compile_library(source, "hcmpc_probe", ("-O0",)) is None
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1, warnings
    assert "is writable by other users" in warnings[0] and "rebuilding" not in warnings[0]
    assert "Read-only file system" in warnings[0]
