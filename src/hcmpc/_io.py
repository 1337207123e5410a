"""File output: every file hcmpc writes appears whole or not at all.

A regular file is written to a temporary sibling in the same directory,
flushed and ``fsync``-ed, then moved over the target with :func:`os.replace`
(atomic on POSIX). An interrupted or failed write leaves the previous file
(or none), never a truncated one, and removes its temporary file.

What the path names decides how it is written (:func:`output_kind`):

- a regular file, or nothing yet: atomically, as above;
- a symbolic link: its final target is replaced atomically and the link is
  kept (``latest.json -> results/run7.json`` updates ``run7.json``);
- a character device or a FIFO (``/dev/null``, ``/dev/stdout``, a named
  pipe), or anything under ``/dev`` or ``/proc``: written through directly,
  never replaced by a file;
- anything else (a folder, a block device, a socket): refused with an
  :class:`OSError` that names the path.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

#: :func:`output_kind` values
ATOMIC, STREAM = "atomic", "stream"
#: folders whose entries are written through, never replaced (devices, /proc/self/fd/N)
STREAM_ROOTS = (Path("/dev"), Path("/proc"))


def output_kind(path: str | Path) -> tuple[str, Path]:
    """How an output ``path`` is written, and the file that is written.

    Returns
    -------
    (str, Path)
        ``(STREAM, path)`` for a character device, a FIFO or a path under
        :data:`STREAM_ROOTS` (opened as given, so ``/dev/stdout`` reaches
        the process's own standard output); ``(ATOMIC, target)`` for a
        regular file or a new name, where ``target`` is ``path`` with every
        symbolic link resolved (the file a link points to is replaced, the
        link itself kept).

    Raises
    ------
    OSError
        ``path`` is a folder, a block device, a socket or another kind of
        file that is not written to (``errno.EISDIR`` / ``errno.EINVAL``),
        or a new name in ``/dev`` or ``/proc`` (``errno.ENOENT``: no file is
        ever created there).
    """
    given = Path(path).expanduser()
    try:
        info = os.stat(given)  # follows links
    except FileNotFoundError:
        info = None
    except OSError as err:  # a link loop, a folder without search permission
        raise OSError(err.errno, err.strerror, str(given)) from err
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise OSError(errno.EISDIR, "is a directory; give a file name", str(given))
    if info is not None and not (stat.S_ISREG(info.st_mode) or stat.S_ISCHR(info.st_mode)
                                 or stat.S_ISFIFO(info.st_mode)):
        raise OSError(errno.EINVAL, "is not a regular file, a character device or a FIFO; hcmpc "
                                    "writes only to those", str(given))
    if info is not None and not stat.S_ISREG(info.st_mode):
        return STREAM, given
    hops = [*_hops(given), Path(os.path.realpath(given))]  # links of the name, of its folders
    if any(hop == root or hop.is_relative_to(root) for hop in hops for root in STREAM_ROOTS):
        if info is None:  # never create files in /dev or /proc
            raise OSError(errno.ENOENT, "no such device or file", str(given))
        return STREAM, given  # e.g. /dev/stdout redirected to a file: appended to
    return ATOMIC, Path(os.path.realpath(given))


def _hops(path: Path, most: int = 40) -> Iterator[Path]:
    """``path`` and every link target on the way to the file it names (absolute)."""
    here = Path(os.path.abspath(path))
    for _ in range(most):
        yield here
        try:
            link = os.readlink(here)
        except OSError:
            return
        here = Path(os.path.abspath(here.parent / link))


def _fsync(fd: int) -> None:
    """``fsync`` where the file supports it (not a pipe, a terminal or ``/dev/null``)."""
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EROFS, errno.EBADF):
            raise


@contextlib.contextmanager
def atomic_path(path: str | Path, mode: int | None = None) -> Iterator[Path]:
    """Yield a path to write; on success the result is at ``path``.

    For writers that need a file name (``matplotlib.figure.Figure.savefig``).
    For a regular file (or a link to one) this is a temporary sibling of the
    target that replaces it at the end; for a device or a FIFO
    (:func:`output_kind`) it is ``path`` itself, written through.

    Parameters
    ----------
    path : str or Path
        The final file.
    mode : int, optional
        Permission bits of the result (default: those of the file replaced,
        else ``0o666`` minus the umask, as for a plain ``open``).
    """
    kind, target = output_kind(path)
    if kind == STREAM:
        yield target
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if mode is None and target.exists():  # a replaced file keeps its permissions
            mode = stat.S_IMODE(os.stat(target).st_mode)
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
    """Write ``path`` by calling ``write(handle)``: atomically, or through a device or FIFO.

    Returns the path as given (a link stays a link; its target holds the data).
    """
    kind, target = output_kind(path)
    if kind == STREAM:
        # appending: through /dev/stdout redirected to a file, earlier output is kept
        with open(target, "ab" if binary else "a",
                  encoding=None if binary else "utf-8") as handle:
            write(handle)
            handle.flush()
            _fsync(handle.fileno())
        return Path(path)
    with atomic_path(target, mode) as tmp, \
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
