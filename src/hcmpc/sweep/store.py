"""Durable sweep rows: a JSON-lines file, one row per line, appended as rows finish.

Each row is written with one ``write`` on a file opened for appending, then
``fsync``-ed, so a finished row survives a crash, a Ctrl-C or a lost worker.
A line torn by a crash mid-write (no final newline, or not JSON) is skipped
when the file is read, and the next row starts on a new line. Rerunning a
sweep with the same store reads it and computes only the rows it lacks
(:func:`hcmpc.sweep.sweep`); rows are matched by their ``key``
(``(N, Ntilde, x0, mode)`` and the hash of the problem and settings).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import stat
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from hcmpc.exceptions import ConfigError, HCMPCError

log = logging.getLogger(__name__)
#: how every row line begins (rows are written with ``key`` first)
ROW_START = '{"key":'


class SweepStore:
    """Rows of sweeps in the JSON-lines file ``path`` (created on the first row).

    Parameters
    ----------
    path : str or Path
        The file. Rows of other sweeps (other problems, settings or grids)
        may share it; they are kept and ignored.
    field : str
        Name reported in errors (``"out"``, ``"--out"``).
    """

    def __init__(self, path: str | Path, field: str = "out") -> None:
        self.path = Path(path)
        self.field = field
        self._fd: int | None = None

    def load(self) -> dict[str, dict[str, Any]]:
        """Every row in the file by key (the last line of a key wins); ``{}`` if there is no file.

        Raises
        ------
        ConfigError
            The path is a folder, or the file is not a sweep row file (its
            first line is not a row).
        """
        if self.path.is_dir():
            raise ConfigError(self.field, f"{str(self.path)!r} is a directory; give a file name")
        if self.path.exists() and not self.path.is_file():  # /dev/null, a FIFO: nothing to reuse
            return {}
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return {}
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(self.field, f"cannot read {str(self.path)!r}: {err}") from err
        lines = text.split("\n")
        complete = lines[:-1]  # the last item follows the final newline (or is torn)
        rows: dict[str, dict[str, Any]] = {}
        torn = 1 if lines[-1].strip() else 0
        for i, line in enumerate(complete):
            if not line.strip():
                continue
            row = _parse(line)
            if row is None:
                if i == 0:
                    raise ConfigError(self.field, f"{str(self.path)!r} is not a file of sweep "
                                                  "rows (JSON lines); choose another file")
                torn += 1
                continue
            rows[row["key"]] = row
        if not complete and torn and not lines[-1].startswith(ROW_START):
            raise ConfigError(self.field, f"{str(self.path)!r} is not a file of sweep rows "
                                          "(JSON lines); choose another file")
        if torn:
            log.warning("%s: %d incomplete line(s) skipped (a write cut short by a crash); "
                        "those rows are computed again", self.path, torn)
        return rows

    def append(self, row: dict[str, Any]) -> None:
        """Append ``row`` (JSON-ready, with a ``key``) as one line and ``fsync`` it.

        Raises
        ------
        HCMPCError
            The file cannot be written (the message names it).
        """
        line = json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n"
        size: int | None = None
        try:
            fd = self._open()
            regular = stat.S_ISREG(os.fstat(fd).st_mode)
            size = os.fstat(fd).st_size if regular else None
            if size and os.pread(fd, 1, size - 1) != b"\n":
                line = "\n" + line  # a torn last line stays alone on its line
            data = line.encode("utf-8")
            while data:
                data = data[os.write(fd, data):]
            if regular:
                os.fsync(fd)
        except OSError as err:
            if size is not None and self._fd is not None:  # a line cut short (full disk): undone
                with contextlib.suppress(OSError):
                    os.ftruncate(self._fd, size)
            raise HCMPCError(f"cannot write {str(self.path)!r}: {err.strerror or err}") from err

    def _open(self) -> int:
        if self._fd is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        return self._fd

    def close(self) -> None:
        """Close the file (appending again reopens it)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _parse(line: str) -> dict[str, Any] | None:
    try:
        row = json.loads(line)
    except ValueError:
        return None
    if not isinstance(row, dict) or not isinstance(row.get("key"), str) or "N" not in row:
        return None
    return row


class RowSink:
    """Where a running sweep appends its rows: ``store``, or a fallback when it cannot be written.

    When a row cannot be appended to ``store`` (read-only folder, full disk)
    it and every later row go to a new JSON-lines file in the system's
    temporary folder, and one warning names both files; when that fails too,
    the rows are kept in memory only (the sweep's result still has them all).
    A failed append never leaves a cut line (:meth:`SweepStore.append`).
    """

    def __init__(self, store: SweepStore | None) -> None:
        self.store = store

    def append(self, row: dict[str, Any]) -> None:
        if self.store is None:
            return
        try:
            self.store.append(row)
            return
        except HCMPCError as err:
            first = str(err)
        failed, self.store = self.store, None
        failed.close()
        try:
            fd, name = tempfile.mkstemp(prefix="hcmpc-sweep-", suffix=".jsonl")
            os.close(fd)
            fallback = SweepStore(name, failed.field)
            fallback.append(row)
        except (HCMPCError, OSError) as err:
            log.warning("%s; the rows of this sweep are kept in memory only (%s)", first, err)
            return
        self.store = fallback
        log.warning("%s; this and the later rows of this sweep go to %s instead", first, name)

    def close(self) -> None:
        if self.store is not None:
            self.store.close()
