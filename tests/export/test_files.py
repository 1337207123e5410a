"""An export appears whole or not at all, and never writes through a link (issue 30, item 13)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hcmpc import HCMPC, export
from hcmpc.compilation import find_compiler
from hcmpc.examples import scalar
from hcmpc.exceptions import HCMPCError
from hcmpc.export import files
from hcmpc.export.files import STAGING_PREFIX

ROOT = Path(__file__).resolve().parents[2]


def _mpc() -> HCMPC:
    return HCMPC(scalar.problem(5, 3))


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(STAGING_PREFIX)]


def test_a_makefile_link_in_out_is_replaced_not_written_through(tmp_path):
    out, outside = tmp_path / "ctrl", tmp_path / "precious.txt"
    out.mkdir()
    outside.write_text("keep me")
    (out / "Makefile").symlink_to(outside)
    export(_mpc(), out, verify_export=False)
    assert outside.read_text() == "keep me"
    assert not (out / "Makefile").is_symlink() and "CFLAGS" in (out / "Makefile").read_text()


def test_a_full_disk_leaves_no_file_and_the_old_export_intact(tmp_path, monkeypatch):
    out = tmp_path / "ctrl"
    export(_mpc(), out, verify_export=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = []

    def full(handle, data):
        calls.append(len(data))
        if len(calls) == 3:
            handle.write(data[: len(data) // 2])  # a partial write, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        handle.write(data)

    monkeypatch.setattr(files, "_write", full)
    with pytest.raises(HCMPCError, match="No space left on device"):
        export(HCMPC(scalar.problem(6, 3)), out, verify_export=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not _leftovers(out)
    new = tmp_path / "new"
    calls.clear()
    with pytest.raises(HCMPCError, match="nothing was exported"):
        export(_mpc(), new, verify_export=False)
    assert not new.exists() and not _leftovers(tmp_path)


def test_a_folder_in_the_way_is_refused_before_anything_moves(tmp_path):
    out = tmp_path / "ctrl"
    export(_mpc(), out, verify_export=False)
    before = (out / "hcmpc_controller.c").read_bytes()
    (out / "README.md").unlink()
    (out / "README.md").mkdir()
    with pytest.raises(HCMPCError, match="is a folder"):
        export(HCMPC(scalar.problem(6, 3)), out, verify_export=False)
    assert (out / "hcmpc_controller.c").read_bytes() == before and not _leftovers(out)


SIGTERM_SCRIPT = """
import os, signal, sys
from hcmpc import HCMPC, export
from hcmpc.examples import scalar
from hcmpc.interrupts import signals_as_interrupts

def progress(message, fraction):
    if message.startswith("verifying: closed loop 2"):
        os.kill(os.getpid(), signal.SIGTERM)

with signals_as_interrupts():
    try:
        export(HCMPC(scalar.problem(5, 3)), sys.argv[1], x0=[4.0], steps=20, progress=progress)
    except KeyboardInterrupt:
        sys.exit(143)
sys.exit(0)
"""


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_sigterm_during_the_verification_leaves_no_export(tmp_path):
    out = tmp_path / "ctrl"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "HCMPC_CACHE_DIR": str(tmp_path / "c")}
    proc = subprocess.run([sys.executable, "-c", SIGTERM_SCRIPT, str(out)], env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 143, proc.stderr[-2000:]
    assert not out.exists() and not _leftovers(tmp_path)


def test_a_killed_exports_staging_folder_is_named_and_removed_later(tmp_path):
    out = tmp_path / "ctrl"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    stale = tmp_path / f"{STAGING_PREFIX}{dead}-abc"
    stale.mkdir()
    (stale / "hcmpc_controller.c").write_text("half")
    export(_mpc(), out, verify_export=False)
    assert not stale.exists() and (out / "README.md").exists()
