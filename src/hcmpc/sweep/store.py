"""Durable sweep rows: the resumable store of :mod:`hcmpc.execution.store`, one row per line.

Rows are appended as they finish (one ``write`` + ``fsync`` each, signals
deferred); a torn last line is skipped when the file is read. Rerunning a
sweep with the same store computes only the rows it lacks
(:func:`hcmpc.sweep.sweep`); rows are matched by their ``key``
(``(N, Ntilde, x0, mode)`` and the hash of the problem and settings), so the
rows of other sweeps in the same file are kept and ignored.

A row is reused only when its keyed digest verifies (:mod:`hcmpc.execution.digests`)
and :class:`RowCheck` accepts it: a row of this sweep's grid (its ``N``,
``Ntilde``, ``x0``, mode and run those of the task its key names), every field
of the type and range it has when computed (``J`` a finite number or null, a
certified alpha in ``(0, 1]``, the certificate's ``N``/``Ntilde`` the row's).
Any other row is computed again, with a warning, and never reaches the result
or the recommendation.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hcmpc.execution.store import Sink, Store
from hcmpc.sweep.result import ALPHA_NAMES
from hcmpc.sweep.spec import Task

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


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _optional(v: Any, test: Any) -> bool:
    return v is None or test(v)


def _table(v: Any, test: Any) -> bool:
    return isinstance(v, Mapping) and all(isinstance(k, str) and test(x) for k, x in v.items())


#: the fields of a row and the test each must pass (as :class:`~hcmpc.sweep.result.SweepRow`
#: writes them)
FIELDS = {
    "status": lambda v: isinstance(v, str), "message": lambda v: isinstance(v, str),
    "backend": lambda v: _optional(v, lambda s: isinstance(s, str)),
    "value_initial": lambda v: _optional(v, _real),
    "closed_loop_cost": lambda v: _optional(v, _real),
    "steps": lambda v: _optional(v, _count), "converged_step": lambda v: _optional(v, _count),
    "truncated": lambda v: _optional(v, lambda b: isinstance(b, bool)),
    "solve_time_ms": lambda v: _table(v, lambda x: _real(x) and x >= 0),
    "solve_time_ms_steady": lambda v: _table(v, lambda x: _real(x) and x >= 0),
    "problem_size": lambda v: _table(v, _count),
    "constraint_violation_max": lambda v: _optional(v, _real),
    "raw_status": lambda v: isinstance(v, str),
    "null_reasons": lambda v: _table(v, lambda s: isinstance(s, str)),
    "elapsed_s": lambda v: _real(v) and v >= 0, "worker": lambda v: isinstance(v, str),
    "built": lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v),
}


class RowCheck:
    """``check(row)``: why a stored row must not be reused by this sweep, or None.

    Parameters
    ----------
    tasks : iterable of Task
        The rows of this sweep's grid.
    spec, mode : str
        The run's key and certification mode, which every row repeats.
    """

    def __init__(self, tasks: Iterable[Task], spec: str, mode: str) -> None:
        self.tasks = {t.key: t for t in tasks}
        self.spec, self.mode = spec, mode

    def __call__(self, row: dict[str, Any]) -> str | None:
        task = self.tasks.get(row.get("key"))  # type: ignore[arg-type]
        if task is None:
            return None  # a row of another sweep: not reused by this one anyway
        head = {"spec": self.spec, "N": task.N, "Ntilde": task.Ntilde, "x0": list(task.x0),
                "mode": self.mode}
        for name, want in head.items():
            got = row.get(name)
            if got != want or type(got) is not type(want):
                return f"its {name} {got!r} is not its grid point's {want!r}"
        for name, test in FIELDS.items():
            if name in row and not test(row[name]):
                return f"its {name} {row[name]!r} is not of the type or range a row has"
        cert = row.get("certificate")
        return None if cert is None else _certificate(cert, task)


def _number_or_label(v: Any) -> bool:
    """A constant or bound: a finite number or null, a label, a flag, or a table of numbers."""
    if isinstance(v, Mapping):
        return _table(v, _real)
    return isinstance(v, (str, bool)) or _optional(v, _real)


def _certificate(cert: Any, task: Task) -> str | None:
    """Why a row's certification report is not one ``task`` could have produced, or None."""
    if not isinstance(cert, Mapping):
        return "its certificate is not a report"
    if (cert.get("N"), cert.get("Ntilde")) != (task.N, task.Ntilde):
        return f"its certificate is of another pair ({cert.get('N')}, {cert.get('Ntilde')})"
    certs = cert.get("certificates")
    if not isinstance(certs, Mapping):
        return "its certificate has no certificates"
    for name, c in certs.items():
        if not (isinstance(c, Mapping) and isinstance(c.get("status"), str)
                and _optional(c.get("value"), _real)):
            return f"its {name} is not a value and a status"
        if name in ALPHA_NAMES and c["status"] == "certified" and not (
                c["value"] is not None and 0.0 < c["value"] <= 1.0):
            return f"its {name} = {c['value']!r} is certified outside (0, 1]"
    for part in ("constants", "bounds"):
        table = cert.get(part) or {}
        if not isinstance(table, Mapping) or not all(_number_or_label(v) for v in table.values()):
            return f"its {part} are not numbers"
    return None
