"""Progress of long commands on stderr (CLI layer only; the library reports through callbacks).

On a terminal, a `rich <https://rich.readthedocs.io>`_ progress display: a
spinner, the current stage, a bar when the amount of work is known, and the
elapsed time; it disappears when the command ends. Otherwise (a pipe, a file,
CI) one line per stage that runs for longer than :data:`QUIET_S` seconds,
``hcmpc: simulate: closed loop (200 steps)...``, and for long bars a line
every quarter and at least every :data:`hcmpc.progress.EVERY_S` seconds:
short commands print nothing extra, so their output stays what scripts expect.

Notices the CLI prints while a display is shown (compile announcements,
warnings) go through :func:`write_line`, above the display.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Self, TextIO

from hcmpc.progress import EVERY_S

#: a stage shorter than this prints nothing when stderr is not a terminal
QUIET_S = 2.0

_ACTIVE: list[Reporter] = []


def write_line(text: str, stream: TextIO | None = None) -> None:
    """Print one line on stderr, above the progress display when one is shown."""
    if _ACTIVE and _ACTIVE[-1].live is not None:
        _ACTIVE[-1].live.console.print(text, markup=False, highlight=False, soft_wrap=True)
        return
    print(text, file=stream or sys.stderr, flush=True)


class Reporter:
    """Progress of one command.

    Parameters
    ----------
    command : str
        The command's name (``"simulate"``), the prefix of its lines.
    stream : file, optional
        Where to draw (default ``sys.stderr``).
    enabled : bool
        ``False`` (``--json`` output piped on, tests) draws nothing at all.
    clock : callable, optional
        Monotonic seconds (default ``time.monotonic``; tests pass their own and call
        :meth:`tick` instead of waiting for the line printer's thread).
    """

    def __init__(self, command: str, stream: TextIO | None = None, enabled: bool = True,
                 clock: Callable[[], float] | None = None) -> None:
        self.command = command
        self._clock = clock or time.monotonic
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self.live: Any = None
        self._task: Any = None
        self._stage = ""
        self._since = self._last_line = self._clock()
        self._announced = False
        self._quarter = -1
        self._done = 0
        self._total: int | None = None
        self._percent = False  # fraction() reports: percent, a line per message
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle --------------------------------------------------------------------------
    def __enter__(self) -> Self:
        if not self.enabled:
            return self
        if self.tty:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                SpinnerColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            class Count(MofNCompleteColumn):
                """``done/total``, or nothing while the amount of work is unknown."""

                def render(self, task: Any) -> Any:
                    from rich.text import Text

                    return super().render(task) if task.total is not None else Text("")

            console = Console(file=self.stream, stderr=self.stream is sys.stderr)
            self.live = Progress(SpinnerColumn(), TextColumn(f"{self.command}: "
                                                             "{task.description}"),
                                 BarColumn(), Count(), TimeElapsedColumn(),
                                 TimeRemainingColumn(), console=console, transient=True)
            self.live.start()
            self._task = self.live.add_task("starting", total=None)
        else:
            self._thread = threading.Thread(target=self._watch, name="hcmpc-progress",
                                            daemon=True)
            self._thread.start()
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop drawing (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self.live is not None:
            self.live.stop()
            self.live = None
        if self in _ACTIVE:
            _ACTIVE.remove(self)

    # -- reports ----------------------------------------------------------------------------
    def stage(self, text: str, total: int | None = None) -> None:
        """A new stage (with ``total`` units of work when known)."""
        if not self.enabled:
            return
        with self._lock:
            self._stage, self._total, self._done = text, total, 0
            self._since, self._announced, self._quarter = self._clock(), False, -1
        if self.live is not None:
            self.live.update(self._task, description=text, total=total, completed=0)

    def advance(self, done: int, total: int | None = None) -> None:
        """``done`` of ``total`` units of the current stage are complete."""
        if not self.enabled:
            return
        with self._lock:
            self._done = done
            if total is not None:
                self._total = total
        if self.live is not None:
            self.live.update(self._task, completed=done, total=self._total)

    def steps(self, text: str, total: int) -> Callable[[int, int], None]:
        """Start a stage of ``total`` steps; returns the ``progress(done, total)`` callback."""
        self.stage(text, total)
        return self.advance

    def fraction(self, message: str, fraction: float) -> None:
        """``progress(message, fraction)`` callbacks (the reproductions): a bar out of 100."""
        if not self.enabled:
            return
        frac = min(max(float(fraction), 0.0), 1.0) if math.isfinite(float(fraction)) else 0.0
        with self._lock:
            changed = message != self._stage
        if changed:
            with self._lock:
                self._stage = message
                if self._announced:  # a new message after the first: a new line when shown
                    self._announced = False
                    self._since = self._clock() - QUIET_S
        if self.live is not None:
            self.live.update(self._task, description=message, total=100,
                             completed=round(100 * frac))
        with self._lock:
            self._total, self._done, self._percent = 100, round(100 * frac), True

    # -- the line printer (not a terminal) --------------------------------------------------
    def _watch(self) -> None:
        while not self._stop.wait(0.2):
            line = self.tick()
            if line is not None:
                try:
                    print(line, file=self.stream, flush=True)
                except (OSError, ValueError):
                    return

    def tick(self) -> str | None:
        """The line to print now, if any: a stage's first after :data:`QUIET_S` seconds, then
        one per quarter of a counted stage and one at least every :data:`EVERY_S` seconds."""
        with self._lock:
            now = self._clock()
            elapsed = now - self._since
            stage, done, total = self._stage, self._done, self._total
            line = None
            count = ((f" ({done}%)" if self._percent else f" ({done} of {total})") if total
                     else "")
            if stage and not self._announced and elapsed >= QUIET_S:
                self._announced = True
                line = f"hcmpc: {self.command}: {stage}...{count}"
            elif self._announced and total and not self._percent:
                quarter = int(4 * done / total)
                if quarter > self._quarter and 0 < quarter < 4:
                    self._quarter = quarter
                    line = f"hcmpc: {self.command}: {stage}: {done} of {total}"
            if line is None and self._announced and now - self._last_line >= EVERY_S:
                line = f"hcmpc: {self.command}: {stage}{count}, {round(elapsed)} s so far"
            if line is not None and self._quarter < 0 and total:
                self._quarter = int(4 * done / total)
            if line is not None:
                self._last_line = now
        return line
