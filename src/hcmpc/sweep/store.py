"""Durable sweep rows: the resumable store of :mod:`hcmpc.execution.store`, one row per line.

Rows are appended as they finish (one ``write`` + ``fsync`` each, signals
deferred); a torn last line is skipped when the file is read. Rerunning a
sweep with the same store computes only the rows it lacks
(:func:`hcmpc.sweep.sweep`); rows are matched by their ``key``
(``(N, Ntilde, x0, mode)`` and the hash of the problem and settings), so the
rows of other sweeps in the same file are kept and ignored.
"""

from __future__ import annotations

import logging
from pathlib import Path

from hcmpc.execution.store import Sink, Store

#: how every row line begins (rows are written with ``key`` first)
ROW_START = '{"key":'


class SweepStore(Store):
    """Rows of sweeps in the JSON-lines file ``path`` (created on the first row).

    Parameters
    ----------
    path : str or Path
        The file. Rows of other sweeps (other problems, settings or grids)
        may share it; they are kept and ignored.
    field : str
        Name reported in errors (``"out"``, ``"--out"``).
    """

    log = logging.getLogger(__name__)

    def __init__(self, path: str | Path, field: str = "out") -> None:
        super().__init__(path, field, what="sweep rows")


class RowSink(Sink):
    """Where a running sweep appends its rows (:class:`hcmpc.execution.store.Sink`)."""

    def __init__(self, store: SweepStore | None) -> None:
        super().__init__(store, "hcmpc-sweep-")
