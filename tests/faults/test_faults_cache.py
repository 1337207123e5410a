"""Issue 10, item 2: the compile cache is private, verified before loading, and self-healing.

Most tests compile one tiny CasADi function (a fraction of a second); two run
the CLI with the fatrop backend in a child process, so that a library that
would crash the loader shows up as a signal instead of killing the test run.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import pytest

from hcmpc import cache, compilation
from hcmpc.solvers import codegen

from .conftest import assert_clean, run_child

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="no C compiler")
is_root = hasattr(os, "getuid") and os.getuid() == 0
PLANTED = """
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) fclose(f);
}
"""


def _tiny() -> tuple[str, str]:
    x = ca.SX.sym("x")
    fun = ca.Function("hc_probe", [x], [2 * x + 1])
    return codegen.generate_source([fun], "hcmpc_probe"), "hcmpc_probe"


def _build(flags: tuple[str, ...] = ("-O0",)) -> codegen.CompiledLibrary | None:
    source, name = _tiny()
    return codegen.compile_library(source, name, flags)


def _plant(target: Path, marker: Path) -> None:
    c_file = target.parent / "planted.c"
    c_file.write_text(PLANTED % marker)
    subprocess.run([GCC, "-shared", "-fPIC", str(c_file), "-o", str(target)], check=True)
    c_file.unlink()


def _running(pid: int, wait: float = 10.0) -> bool:
    """Whether ``pid`` is still running after ``wait`` s (a zombie waiting to be reaped is not)."""
    deadline = time.monotonic() + wait
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return False
            state = "R"
        if state in ("Z", "X"):
            return False
        if time.monotonic() > deadline:
            return True
        time.sleep(0.1)


def _warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


@needs_gcc
def test_private_by_construction_whatever_the_umask(private_cache: Path) -> None:
    old = os.umask(0)
    try:
        lib = _build()
    finally:
        os.umask(old)
    assert lib is not None and not lib.cache_hit
    for path in (private_cache, private_cache / "kernels"):
        assert stat.S_IMODE(path.stat().st_mode) == 0o700
    record = lib.path.with_suffix(".json")
    for path in (lib.path, record):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    data = json.loads(record.read_text())
    assert data["sha256"] == cache.file_sha256(lib.path) and data["size"] == lib.path.stat().st_size
    assert lib.function("hc_probe")(3.0) == 7.0
    again = _build()
    assert again is not None and again.cache_hit and again.path == lib.path


@needs_gcc
@pytest.mark.parametrize("damage", ["planted", "truncated", "garbage", "empty", "no-record",
                                    "bad-record", "group-writable", "symlink"])
def test_damaged_library_is_rebuilt_not_loaded(damage: str, tmp_path: Path,
                                                caplog: pytest.LogCaptureFixture) -> None:
    lib = _build()
    assert lib is not None
    target, record = lib.path, lib.path.with_suffix(".json")
    marker = tmp_path / "constructor-ran"
    size = target.stat().st_size
    if damage == "planted":
        _plant(target, marker)
    elif damage == "truncated":
        os.truncate(target, size // 3)
    elif damage == "garbage":
        target.write_bytes(os.urandom(size))
    elif damage == "empty":
        target.write_bytes(b"")
    elif damage == "no-record":
        record.unlink()
    elif damage == "bad-record":
        record.write_text("{not json")
    elif damage == "group-writable":
        os.chmod(target, 0o620)
    elif damage == "symlink":
        other = tmp_path / "other.so"
        _plant(other, marker)
        target.unlink()
        target.symlink_to(other)
    with caplog.at_level(logging.INFO, logger="hcmpc.solvers.codegen"):
        rebuilt = _build()
    assert rebuilt is not None and not rebuilt.cache_hit
    assert any("rebuilding it" in w for w in _warnings(caplog)), caplog.text
    assert not target.is_symlink() and stat.S_IMODE(target.stat().st_mode) == 0o600
    assert rebuilt.function("hc_probe")(1.0) == 3.0
    assert not marker.exists()  # the planted constructor never ran


@needs_gcc
@pytest.mark.skipif(not is_root, reason="changing a file's owner needs root")
def test_library_owned_by_another_user_is_replaced(caplog: pytest.LogCaptureFixture) -> None:
    lib = _build()
    assert lib is not None
    os.chown(lib.path, 4242, -1)
    with caplog.at_level(logging.WARNING, logger="hcmpc.solvers.codegen"):
        rebuilt = _build()
    assert rebuilt is not None and rebuilt.path.stat().st_uid == os.getuid()
    assert any("owned by another user (uid 4242)" in w for w in _warnings(caplog))


@needs_gcc
def test_library_changed_after_verification_is_refused() -> None:
    lib = _build()
    assert lib is not None
    lib.path.write_bytes(b"\x7fELF" + os.urandom(64))
    with pytest.raises(cache.CacheUnavailable, match="refusing to load it"):
        lib.function("hc_probe")


@pytest.mark.parametrize("state", ["file", "other-writable", "symlink", "foreign-owner"])
def test_unusable_cache_folder_falls_back_with_one_warning(
        state: str, private_cache: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    if state == "file":
        private_cache.write_text("not a folder")
    elif state == "other-writable":
        private_cache.mkdir()
        os.chmod(private_cache, 0o777)
    elif state == "symlink":
        (tmp_path / "real").mkdir(mode=0o700)
        private_cache.symlink_to(tmp_path / "real")
    else:
        if not is_root:
            pytest.skip("changing a folder's owner needs root")
        private_cache.mkdir(mode=0o700)
        os.chown(private_cache, 4242, -1)
    with caplog.at_level(logging.WARNING, logger="hcmpc.solvers.codegen"):
        assert _build() is None
    warnings = _warnings(caplog)
    assert len(warnings) == 1 and "uses interpreted CasADi functions" in warnings[0]
    assert "\n" not in warnings[0]


@needs_gcc
@pytest.mark.parametrize("fault", [errno.ENOSPC, errno.EROFS])
def test_full_or_read_only_disk_falls_back(fault: int, private_cache: Path,
                                           monkeypatch: pytest.MonkeyPatch,
                                           caplog: pytest.LogCaptureFixture) -> None:
    def refuse(src, dst):
        raise OSError(fault, os.strerror(fault))

    monkeypatch.setattr(compilation.os, "replace", refuse)
    with caplog.at_level(logging.WARNING, logger="hcmpc.solvers.codegen"):
        assert _build() is None
    warnings = _warnings(caplog)
    assert len(warnings) == 1 and os.strerror(fault) in warnings[0], warnings
    assert not [p for p in (private_cache / "kernels").iterdir()]  # no build folder left


@needs_gcc
def test_stale_build_folders_are_removed(private_cache: Path) -> None:
    kernels = codegen.cache_dir()
    dead = kernels / ".build-999999999-abcd"  # no such process
    dead.mkdir()
    (dead / "probe.c").write_text("int x;")
    old_tmp = kernels / ".x.so.1234.tmp"
    old_tmp.write_text("")
    os.utime(old_tmp, (time.time() - 2 * 86400,) * 2)
    live = kernels / f".build-{os.getppid()}-efgh"  # a process that is running
    live.mkdir()
    assert _build() is not None
    assert not dead.exists() and not old_tmp.exists() and live.exists()


def test_string_flags_are_an_error() -> None:
    source, name = _tiny()
    with pytest.raises(Exception, match=r"solver\.options\.flags: expected a list of compiler "
                                        r"flags"):
        codegen.compile_library(source, name, "-O2")  # type: ignore[arg-type]


FAKE_GCC = """#!/bin/sh
sleep 300 &
echo "$$ $!" > "{pids}"
wait
"""


def test_sigterm_during_a_compile_leaves_no_compiler_and_no_build_folder(
        tmp_path: Path, private_cache: Path) -> None:
    fake = tmp_path / "bin"
    fake.mkdir()
    pids = tmp_path / "gcc.pids"
    (fake / "gcc").write_text(FAKE_GCC.format(pids=pids))
    (fake / "gcc").chmod(0o755)
    env = dict(os.environ, PATH=f"{fake}{os.pathsep}{os.environ['PATH']}")
    proc = subprocess.Popen([sys.executable, "-m", "hcmpc.cli", "simulate", "scalar", "--backend",
                             "fatrop", "--steps", "3"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (pids.exists() and pids.read_text().strip()):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "compiling fatrop solver for N = 5 (first use, cached afterwards)..." in err
    assert "interrupted by SIGTERM" in err and "Traceback" not in err
    for pid in map(int, pids.read_text().split()):
        assert not _running(pid), pid
    assert list((private_cache / "kernels").iterdir()) == []


@needs_gcc
def test_cli_heals_a_truncated_or_planted_fatrop_library(tmp_path: Path,
                                                         private_cache: Path) -> None:
    args = ["simulate", "scalar", "--backend", "fatrop", "--steps", "3", "--json"]
    first = run_child(args, cwd=tmp_path)
    assert_clean(first, [0])
    assert "compiling fatrop solver for N = 5" in first.err
    (lib,) = (private_cache / "kernels").glob("*.so")
    os.truncate(lib, lib.stat().st_size // 2)  # used to end every later run with SIGBUS
    second = run_child(args, cwd=tmp_path)
    assert_clean(second, [0, 2])
    assert "is truncated or changed" in second.err and "rebuilding it" in second.err
    marker = tmp_path / "constructor-ran"
    _plant(lib, marker)
    third = run_child(args, cwd=tmp_path)
    assert_clean(third, [0, 2])
    assert "rebuilding it" in third.err  # its size or SHA-256 differs from the record
    assert not marker.exists()
    assert json.loads(third.out)["value_initial"] == pytest.approx(
        json.loads(first.out)["value_initial"], rel=1e-6)
