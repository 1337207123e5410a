"""Atomic file output: every file hcmpc writes appears whole or not at all.

A file is written to a temporary sibling in the same directory, flushed and
``fsync``-ed, then moved over the target with :func:`os.replace` (atomic on
POSIX). An interrupted or failed write leaves the previous file (or none),
never a truncated one, and removes its temporary file.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_path(path: str | Path, mode: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    For writers that need a file name (``matplotlib.figure.Figure.savefig``).

    Parameters
    ----------
    path : str or Path
        The final file.
    mode : int, optional
        Permission bits of the result (default: ``0o666`` minus the umask, as
        for a plain ``open``).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if mode is None:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write(path: str | Path, write: Callable[[IO[Any]], object], binary: bool = False,
                 mode: int | None = None) -> Path:
    """Write ``path`` atomically by calling ``write(handle)`` on a temporary file."""
    with atomic_path(path, mode) as tmp, \
            open(tmp, "wb" if binary else "w", encoding=None if binary else "utf-8") as handle:
        write(handle)
        handle.flush()
    return Path(path)


def atomic_write_text(path: str | Path, text: str, mode: int | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda handle: handle.write(text), mode=mode)


def atomic_write_bytes(path: str | Path, data: bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda handle: handle.write(data), binary=True, mode=mode)


class CurrentStderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """A logging handler that writes to the ``sys.stderr`` of the moment it emits.

    A plain ``StreamHandler(sys.stderr)`` keeps the stream it was created with; when that
    stream is replaced and closed (a test's capture, a redirected CLI call in the same
    process), every later record fails with "I/O operation on closed file".
    """

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self) -> IO[str]:
        return sys.stderr

    @stream.setter
    def stream(self, value: IO[str]) -> None:  # the current stderr is always used
        pass
