"""``progress=True`` in Python: progress of ``certify``, ``simulate`` and ``sweep``.

The library itself reports through callbacks and prints nothing; ``progress=True``
is the caller asking to see it, on stderr:

* on a terminal, a `rich <https://rich.readthedocs.io>`_ bar (the stage, a bar,
  ``done/total`` where the work is counted, the elapsed time and an estimate of
  the time left) that disappears when the call returns;
* anywhere else (a pipe, a log file, CI, a Jupyter notebook, where rich's live
  display would need ``ipywidgets`` and warn without it) plain lines,
  ``hcmpc: simulate: step 20 of 200``: one when the work starts, one per tenth
  of it, one at least every :data:`EVERY_S` seconds while it reports, and one
  when it ends (:class:`Lines`).

A callable is passed on unchanged; ``None`` or ``False`` draw nothing.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

from hcmpc.exceptions import ConfigError

#: the callback shapes: ``fraction(message, fraction)`` (certify), ``steps(done, total)``
#: (simulate), ``sweep(SweepProgress)`` (sweep)
KINDS = ("fraction", "steps", "sweep")

#: off a terminal, a line at least this often (seconds) while the work reports (sweeps
#: included: a long sweep is never silent for more than this between two rows)
EVERY_S = 30.0


def in_notebook() -> bool:
    """Whether this runs in a Jupyter (or Colab) kernel, where a live display needs ipywidgets."""
    ipython = sys.modules.get("IPython")
    get = getattr(ipython, "get_ipython", None)
    shell = get() if callable(get) else None
    name = type(shell).__name__ if shell is not None else ""
    return name in ("ZMQInteractiveShell", "Shell") or "google.colab" in str(type(shell))


def live_display(stream: Any) -> bool:
    """A rich bar for ``stream``: a terminal and not a notebook (else :class:`Lines`)."""
    isatty = getattr(stream, "isatty", None)
    try:
        tty = bool(isatty()) if callable(isatty) else False
    except (OSError, ValueError):
        tty = False
    return tty and not in_notebook()


class Lines:
    """Progress as plain lines (see the module doc), with the callbacks of :class:`Bar`.

    Parameters
    ----------
    label : str
        ``certify``, ``simulate`` or ``sweep``: the prefix of each line.
    stream : file, optional
        Default ``sys.stderr``.
    clock : callable, optional
        Seconds, monotonic (default ``time.monotonic``; tests pass their own).
    every_s : float
        The most seconds between two lines while the work reports.
    """

    def __init__(self, label: str, stream: Any = None, clock: Callable[[], float] | None = None,
                 every_s: float = EVERY_S) -> None:
        self.label, self.stream = label, stream
        self.clock = clock or time.monotonic
        self.every_s = every_s
        self._tenth = -1
        self._last: float | None = None
        self._start = self.clock()

    def _report(self, text: str, fraction: float) -> None:
        """One line when the tenth of the work done moves, the clock says so, or it is done."""
        now = self.clock()
        tenth = math.floor(10 * min(max(fraction, 0.0), 1.0)) if math.isfinite(fraction) else 0
        if tenth < self._tenth:  # a new stage starts from zero
            self._tenth = -1
        due = self._last is None or now - self._last >= self.every_s
        if tenth > self._tenth or due:
            self._tenth = tenth
            self._last = now
            elapsed = round(now - self._start)
            try:
                print(f"hcmpc: {self.label}: {text} ({elapsed} s elapsed)",
                      file=self.stream or sys.stderr, flush=True)
            except (OSError, ValueError):  # a closed stream: progress is not worth an error
                pass

    def fraction(self, message: str, fraction: float) -> None:
        value = float(fraction)
        self._report(f"{message} ({100 * value:.0f}%)" if math.isfinite(value) else message,
                     value)

    def steps(self, done: int, total: int) -> None:
        self._report(f"step {done} of {total}", done / max(total, 1))

    def sweep(self, p: Any) -> None:
        self._report(f"{p.rows_done} of {p.rows_total} rows, {p.pairs_done} of "
                     f"{p.pairs_total} pairs", p.rows_done / max(p.rows_total, 1))

class Bar:
    """A rich progress bar (a terminal) with one callback per :data:`KINDS` entry."""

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
    """The callback for ``progress`` (``True``: a :class:`Bar` on a terminal, else :class:`Lines`).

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
    if not live_display(sys.stderr):
        yield getattr(Lines(label), kind)
        return
    bar = Bar(label)
    bar.live.start()
    try:
        yield getattr(bar, kind)
    finally:
        bar.live.stop()
