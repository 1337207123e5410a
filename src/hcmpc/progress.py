"""``progress=True`` in Python: a progress bar for ``certify``, ``simulate`` and ``sweep``.

The library itself reports through callbacks and prints nothing; ``progress=True``
is the caller asking for a bar. It is drawn with `rich <https://rich.readthedocs.io>`_
(a dependency) on stderr: the stage, a bar, ``done/total`` where the work is
counted, the elapsed time and an estimate of the time left. It disappears when
the call returns. A callable is passed on unchanged; ``None`` or ``False`` draw
nothing.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

from hcmpc.exceptions import ConfigError

#: the callback shapes: ``fraction(message, fraction)`` (certify), ``steps(done, total)``
#: (simulate), ``sweep(SweepProgress)`` (sweep)
KINDS = ("fraction", "steps", "sweep")


class Bar:
    """A rich progress bar with one callback per :data:`KINDS` entry."""

    def __init__(self, label: str, stream: Any = None) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            TaskProgressColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        console = Console(file=stream or sys.stderr)
        self.live = Progress(TextColumn(f"{label}: {{task.description}}"), BarColumn(),
                             TaskProgressColumn(), TimeElapsedColumn(),
                             TextColumn("left"), TimeRemainingColumn(), console=console,
                             transient=True)
        self.task = self.live.add_task("starting", total=100)

    def fraction(self, message: str, fraction: float) -> None:
        self.live.update(self.task, description=message, total=100,
                         completed=100 * min(max(float(fraction), 0.0), 1.0))

    def steps(self, done: int, total: int) -> None:
        self.live.update(self.task, description=f"step {done} of {total}", total=total,
                         completed=done)

    def sweep(self, p: Any) -> None:
        self.live.update(self.task, description=f"{p.rows_done} of {p.rows_total} rows, "
                         f"{p.pairs_done} of {p.pairs_total} pairs", total=max(p.rows_total, 1),
                         completed=p.rows_done)


@contextlib.contextmanager
def progress_callback(progress: Any, label: str, kind: str) -> Iterator[Callable | None]:
    """The callback for ``progress`` (``True``: a :class:`Bar` shown while the block runs).

    Raises
    ------
    ConfigError
        ``progress`` is not ``None``, a bool or a callable.
    """
    if progress is None or progress is False:
        yield None
        return
    if callable(progress):
        yield progress
        return
    if progress is not True:
        raise ConfigError("progress", f"expected True, False, None or a callable, got "
                                      f"{progress!r}")
    bar = Bar(label)
    bar.live.start()
    try:
        yield getattr(bar, kind)
    finally:
        bar.live.stop()
