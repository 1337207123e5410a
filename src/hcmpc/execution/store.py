"""One resumable store of finished work: a JSON-lines file shared by runs, never truncated.

Sweep rows (``hcmpc sweep --out rows.jsonl``) and certification work units
(``hcmpc certify --checkpoint FILE``) are kept the same way:

- A run that writes records first appends a **header** line naming the store
  format and its run key, ``{"format": "hcmpc-store/1", "run": KEY, ...}``
  (where the run has a key: certify's problem data and options); every
  record after it belongs to that run until the next header. A record may
  also carry its run itself (``"run"``; a sweep row's ``"spec"``).
- Each **record** is one JSON object with a ``"key"``, written as one line by
  one ``write`` on a file opened for appending, then ``fsync``-ed, with the
  signals deferred (:func:`hcmpc.interrupts.deferred_signals`): a finished
  record survives a crash, a Ctrl-C or a lost worker.
- A line torn by a crash mid-write (no final newline, or not JSON) is
  skipped when the file is read, and the next record starts on a new line.
- Records of **other runs are kept**: a store is only ever appended to, so a
  rerun with other data (or ``--no-resume``) adds its own section and
  :meth:`Store.load` with ``run=KEY`` returns only the records of that run.
- An output that is no regular file (``/dev/null``, a FIFO) is written
  through and never read back.
- Every record carries a **keyed digest** (``"mac"``, :mod:`hcmpc.execution.digests`)
  of its fields and its run. :meth:`Store.load` returns only the records whose
  digest verifies and that pass the caller's ``check`` (its schema: types,
  ranges, the grid or run they belong to); the others are named in one warning
  and computed again, never merged.

The certification checkpoints of earlier versions (a
``hcmpc-certify-checkpoint/1`` header, then unit lines) read the same way.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.execution import digests
from hcmpc.interrupts import deferred_signals

log = logging.getLogger(__name__)
#: the header's format
FORMAT = "hcmpc-store/1"
#: headers of earlier stores that read the same way
FORMATS = (FORMAT, "hcmpc-certify-checkpoint/1")
#: how every record line begins (records are written with ``key`` first)
RECORD_START = '{"key":'


class Store:
    """Records of runs in the JSON-lines file ``path`` (created on the first record).

    Parameters
    ----------
    path : str or Path
        The file. Records of other runs may share it; they are kept.
    field : str
        Name reported in errors (``"out"``, ``"--checkpoint"``).
    run : str, optional
        The key of this run: :meth:`append` writes a header naming it before
        its first record.
    header : dict, optional
        More fields of that header (``{"units": 12}``).
    what : str
        What the records are, for errors (``"sweep rows"``).
    """

    #: where the warnings of this store go
    log = log

    def __init__(self, path: str | Path, field: str = "out", run: str | None = None,
                 header: dict[str, Any] | None = None, what: str = "records") -> None:
        self.path = Path(path)
        self.field = field
        self.run = run
        self.header = dict(header or {})
        self.what = what
        self._fd: int | None = None
        self._headed = run is None

    def load(self, run: str | None = None,
             check: Callable[[dict[str, Any]], str | None] | None = None
             ) -> dict[str, dict[str, Any]]:
        """The trusted records by key (the last line of a key wins); ``{}`` if there is no file.

        ``run`` given: only the records of that run (their own ``"run"``, else
        the run of the header above them). A device or FIFO is not read. A
        record whose keyed digest does not verify, or for which ``check``
        returns a reason (its schema), is left out with a warning: it is
        computed again.

        Raises
        ------
        ConfigError
            The path is a folder, or the file is not such a store (its first
            line is neither a header nor a record).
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
        records: dict[str, dict[str, Any]] = {}
        owners: dict[str, str | None] = {}
        torn = 1 if lines[-1].strip() else 0
        current: str | None = None
        for i, line in enumerate(complete):
            if not line.strip():
                continue
            item = _parse(line)
            if item is None:
                if i == 0:
                    raise self._foreign()
                torn += 1
                continue
            if "key" not in item:  # a header
                current = item.get("run")
                continue
            owner = item.get("run", current)
            if run is None or owner == run:
                records[item["key"]] = item
                owners[item["key"]] = owner
        if not complete and torn and not (lines[-1].startswith(RECORD_START)
                                          or lines[-1].startswith('{"format":')):
            raise self._foreign()
        if torn:
            self.log.warning("%s: %d incomplete line(s) skipped (a write cut short by a crash); "
                        "those %s are computed again", self.path, torn, self.what)
        return self._trusted(records, owners, check)

    def _trusted(self, records: dict[str, dict[str, Any]], owners: dict[str, str | None],
                 check: Callable[[dict[str, Any]], str | None] | None
                 ) -> dict[str, dict[str, Any]]:
        """``records`` whose digest verifies and that ``check`` accepts; one warning for the rest."""
        out: dict[str, dict[str, Any]] = {}
        refused: list[str] = []
        for key, item in records.items():
            if not digests.verify(item, owners[key]):
                refused.append(f"{key!r} (its keyed digest does not verify: edited, or written "
                               "with another key)")
                continue
            body = {k: v for k, v in item.items() if k != digests.MAC}
            try:
                why = check(body) if check is not None else None
            except Exception as err:  # noqa: BLE001 - a record the check cannot read is refused
                why = f"cannot be checked ({type(err).__name__}: {err})"
            if why:
                refused.append(f"{key!r} ({why})")
                continue
            out[key] = body
        if refused:
            more = f" and {len(refused) - 3} more" if len(refused) > 3 else ""
            self.log.warning("%s: %d of the %s fail verification and are computed again, never "
                             "reused: %s%s", self.path, len(refused), self.what,
                             "; ".join(refused[:3]), more)
        return out

    def _foreign(self) -> ConfigError:
        return ConfigError(self.field, f"{str(self.path)!r} is not a file of {self.what} (JSON "
                                       "lines); choose another file")

    def append(self, record: dict[str, Any]) -> None:
        """Append ``record`` (JSON-ready, ``key`` first) as one line and ``fsync`` it.

        The first record of a run with a key goes with its header, in the
        same write. Signals are deferred while the line is written.

        Raises
        ------
        HCMPCError
            The file cannot be written (the message names it).
        """
        signed = {**record, digests.MAC: digests.sign(record, record.get("run", self.run))}
        text = json.dumps(signed, allow_nan=False, separators=(",", ":")) + "\n"
        if not self._headed:
            head = {"format": FORMAT, "run": self.run, **self.header}
            text = json.dumps(head, allow_nan=False, separators=(",", ":")) + "\n" + text
        size: int | None = None
        with deferred_signals():
            try:
                fd = self._open()
                regular = stat.S_ISREG(os.fstat(fd).st_mode)
                size = os.fstat(fd).st_size if regular else None
                if size and os.pread(fd, 1, size - 1) != b"\n":
                    text = "\n" + text  # a torn last line stays alone on its line
                data = text.encode("utf-8")
                while data:
                    data = data[os.write(fd, data):]
                if regular:
                    os.fsync(fd)
                self._headed = True
            except OSError as err:
                if size is not None and self._fd is not None:  # a cut line (full disk): undone
                    with contextlib.suppress(OSError):
                        os.ftruncate(self._fd, size)
                raise HCMPCError(f"cannot write {str(self.path)!r}: {err.strerror or err}") \
                    from err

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
    """A record (a dict with a string ``key``), a header (without one), or ``None``."""
    try:
        item = json.loads(line)
    except ValueError:
        return None
    if not isinstance(item, dict):
        return None
    if item.get("format") in FORMATS:  # a header; an old checkpoint named its run "key"
        return {"format": item["format"], "run": item.get("run", item.get("key"))}
    if not isinstance(item.get("key"), str):
        return None
    return item


class Sink:
    """Where a run appends its records: ``store``, or a fallback when it cannot be written.

    When a record cannot be appended to ``store`` (read-only folder, full
    disk) it and every later record go to a new JSON-lines file in the
    system's temporary folder, and one warning names both files; when that
    fails too, the records are kept in memory only (the run's result still
    has them all). A failed append never leaves a cut line (:meth:`Store.append`).
    """

    def __init__(self, store: Store | None, prefix: str = "hcmpc-") -> None:
        self.store = store
        self.prefix = prefix

    def append(self, record: dict[str, Any]) -> None:
        if self.store is None:
            return
        try:
            self.store.append(record)
            return
        except HCMPCError as err:
            first = str(err)
        failed, self.store = self.store, None
        failed.close()
        try:
            fd, name = tempfile.mkstemp(prefix=self.prefix, suffix=".jsonl")
            os.close(fd)
            fallback = type(failed)(name, failed.field)
            fallback.run, fallback.header, fallback.what = failed.run, failed.header, failed.what
            fallback._headed = failed.run is None
            fallback.append(record)
        except (HCMPCError, OSError) as err:
            failed.log.warning("%s; the %s of this run are kept in memory only (%s)", first,
                        failed.what, err)
            return
        self.store = fallback
        failed.log.warning("%s; this and the later %s of this run go to %s instead", first,
                    failed.what, name)

    def close(self) -> None:
        if self.store is not None:
            self.store.close()
