"""An export's files appear whole or not at all: written in a fresh folder, then moved in.

:func:`staging` creates a private, empty folder (``.hcmpc-export-incomplete-<pid>-*``)
inside the export folder when it exists, else beside it, so every move is a
rename on one file system. Every file is created there by :func:`write_new`
(``O_CREAT | O_EXCL | O_NOFOLLOW``: never through an existing name or a link),
the library is compiled and verified there, and :func:`publish` moves the
finished files in at the end:

- a new export folder is the staging folder renamed (the whole export appears
  at once);
- into an existing folder each file is moved with :func:`os.replace`, which
  replaces a name, never what it points to: a ``Makefile`` that is a symbolic
  link is replaced by the new file and the link's target is left alone. A name
  that is a folder is refused before anything is moved.

A failure on the way (a full disk, a compiler error, SIGINT or SIGTERM during
the verification) removes the staging folder and leaves the export folder as
it was: there is no half export. A process killed outright (SIGKILL) leaves
only the staging folder, whose name says it is incomplete; the next export of
the same folder removes those of dead processes.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from hcmpc.exceptions import HCMPCError

#: prefix of staging folders (the process id follows)
STAGING_PREFIX = ".hcmpc-export-incomplete-"


def write_new(path: Path, text: str) -> Path:
    """Create ``path`` (which must not exist, nor be a link) holding ``text`` in UTF-8.

    A failed write (``ENOSPC``) removes the partial file and raises :class:`HCMPCError`
    naming it.
    """
    data = text.encode("utf-8")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as err:
        raise HCMPCError(f"cannot write the export file {path}: {err.strerror or err}") from err
    try:
        with os.fdopen(fd, "wb") as handle:
            _write(handle, data)
            handle.flush()
            os.fsync(handle.fileno())
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(path)
        if isinstance(err, OSError):
            raise HCMPCError(f"cannot write the export file {path.name}: "
                             f"{err.strerror or err}; nothing was exported") from err
        raise
    return path


def _write(handle: object, data: bytes) -> None:
    """The one place an export's bytes are written (the tests make it fail)."""
    handle.write(data)  # type: ignore[attr-defined]


def _umask_mode(mode: int) -> int:
    umask = os.umask(0)
    os.umask(umask)
    return mode & ~umask


def _remove_abandoned(base: Path) -> None:
    """Remove the staging folders in ``base`` of processes that no longer run."""
    for entry in base.glob(f"{STAGING_PREFIX}*"):
        try:
            pid = int(entry.name[len(STAGING_PREFIX):].split("-")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
        except (ValueError, OSError):
            continue


@contextlib.contextmanager
def staging(folder: Path) -> Iterator[Path]:
    """A fresh empty folder for the files of an export to ``folder`` (module docstring).

    Removed when the block ends, whether it ends normally (after :func:`publish`
    moved its files) or with an exception or interrupt.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise HCMPCError(f"cannot export to {folder}: it exists and is not a folder")
    base = folder if folder.is_dir() else folder.parent
    try:
        base.mkdir(parents=True, exist_ok=True)
        _remove_abandoned(base)
        tmp = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=base))
    except OSError as err:
        raise HCMPCError(f"cannot export to {folder}: {err.strerror or err}") from err
    try:
        yield tmp
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def publish(staged: Path, folder: Path) -> list[Path]:
    """Move every file of ``staged`` into ``folder``; returns their final paths, README last.

    Raises
    ------
    HCMPCError
        A destination is a folder (nothing is moved), or a move fails.
    """
    folder = Path(folder)
    ordered = sorted(os.listdir(staged), key=lambda n: (n == "README.md", n))
    try:
        if not folder.exists() and not folder.is_symlink():  # the whole export at once
            os.chmod(staged, _umask_mode(0o777))
            os.rename(staged, folder)
            return [folder / n for n in ordered]
        for name in ordered:
            if (folder / name).is_dir() and not (folder / name).is_symlink():
                raise OSError(errno.EISDIR, "is a folder", str(folder / name))
        for name in ordered:  # the README last: once it is there, every file is
            os.replace(staged / name, folder / name)
    except OSError as err:
        raise HCMPCError(f"cannot move the export into {folder}: {err.strerror or err}"
                         + (f" ({err.filename})" if err.filename else "")) from err
    return [folder / n for n in ordered]
