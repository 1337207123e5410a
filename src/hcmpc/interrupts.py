"""SIGINT and SIGTERM as one exception that carries what was computed so far.

Long runs (a closed loop, a sweep, a reproduction, an a posteriori
certificate) must not lose their work when they are stopped. Inside
:func:`signals_as_interrupts`, both signals raise :class:`Interrupted`, a
:class:`KeyboardInterrupt` (so ``except Exception`` in user or library code
does not swallow it) that records the signal and the exit status a command
should end with (``128 + signal``: 130 for SIGINT, 143 for SIGTERM).

Code that holds partial results catches it, attaches them and re-raises::

    try:
        for k in range(steps):
            ...
    except KeyboardInterrupt as err:
        raise interrupted(err, partial=result_so_far) from None

and the command that writes files marks them with :func:`mark_partial`
before writing (``"partial": true``, ``"interrupted_by": "SIGTERM"``).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator, Mapping
from types import FrameType
from typing import Any

#: the signals turned into :class:`Interrupted`
SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal.

    Parameters
    ----------
    signum : int
        The signal (``signal.SIGINT`` for a plain Ctrl-C).
    partial : object, optional
        What the interrupted code had computed (e.g. a
        :class:`~hcmpc.closed_loop.ClosedLoopResult` with ``status = "interrupted"``).
    note : str
        Where the partial data went, for the one-line message
        (``"partial results in hcmpc-results/scalar"``).

    Attributes
    ----------
    exit_code : int
        ``128 + signum`` (130 for SIGINT, 143 for SIGTERM).
    signal_name : str
        ``"SIGINT"``, ``"SIGTERM"``.
    """

    def __init__(self, signum: int = signal.SIGINT, partial: Any = None, note: str = "") -> None:
        self.signum = int(signum)
        self.partial = partial
        self.note = note
        super().__init__(f"interrupted by {self.signal_name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def signal_name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"


def interrupted(err: BaseException, partial: Any = None) -> Interrupted:
    """``err`` as an :class:`Interrupted` (a plain ``KeyboardInterrupt`` is SIGINT).

    ``partial``, when given, replaces what ``err`` carried.
    """
    out = err if isinstance(err, Interrupted) else Interrupted(signal.SIGINT)
    if partial is not None:
        out.partial = partial
    return out


#: a signal received while compiled code (a CasADi solver) swallowed the exception it raised
_pending: list[int] = []


def _raise(signum: int, frame: FrameType | None) -> None:
    _pending.append(signum)
    raise Interrupted(signum)


def raise_pending() -> None:
    """Raise :class:`Interrupted` for a signal whose exception was swallowed.

    A signal that arrives while a compiled solver runs (CasADi's IPOPT, fatrop)
    raises inside a callback that the solver catches and turns into a failed
    solve; solvers call this after every solve so that the run still stops.
    """
    if _pending:
        signum = _pending.pop()
        _pending.clear()
        raise Interrupted(signum)


def clear_pending() -> None:
    """Forget a signal whose :class:`Interrupted` has been handled."""
    _pending.clear()


@contextlib.contextmanager
def signals_as_interrupts(signals: tuple[signal.Signals, ...] = SIGNALS) -> Iterator[None]:
    """Within the block, the given signals raise :class:`Interrupted` in the main thread.

    Handlers another component installed (anything but the default action
    or Python's own SIGINT handler) are left alone, and every handler is
    restored on exit. Outside the main thread this does nothing (Python
    delivers signals to the main thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[signal.Signals, Any] = {}
    for sig in signals:
        current = signal.getsignal(sig)
        if current in (signal.SIG_DFL, signal.default_int_handler) or current is None:
            previous[sig] = current
            signal.signal(sig, _raise)
    try:
        yield
    finally:
        _pending.clear()
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


#: compiled solves of problems with more entries than this (e.g. ``n_var * (n_var + rows)``)
#: run in a worker thread (:func:`interruptible`); smaller ones are short, and the thread
#: would only cost time
INTERRUPTIBLE_SIZE = 10**6
#: a solver whose solve took longer than this [s] runs its next ones in a worker thread
#: (the thread costs about 50 us; a signal then waits for no solve)
SLOW_SOLVE = 0.05


def interruptible(call: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``call(*args, **kwargs)`` in a worker thread, so that a signal is acted on at once.

    A compiled solver that releases the GIL (DAQP does) runs for as long as
    it needs, but Python runs a signal handler only between bytecodes of the
    main thread: SIGTERM during one long solve was acted on when the solve
    ended (75 s at N = 5000). Here the main thread waits on the worker,
    which a signal interrupts, so :class:`Interrupted` is raised within
    milliseconds; the abandoned solve finishes in its daemon thread and its
    result is dropped. Outside the main thread ``call`` runs directly.
    """
    if threading.current_thread() is not threading.main_thread():
        return call(*args, **kwargs)
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = call(*args, **kwargs)
        except BaseException as err:  # noqa: BLE001 - handed to the caller below
            box["error"] = err

    worker = threading.Thread(target=run, name="hcmpc-solve", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.2)  # a signal runs its handler here (it may raise Interrupted)
    if "error" in box:
        raise box["error"]
    return box["value"]


#: signals during :func:`deferred_signals` after which it gives up deferring (a stuck write)
ESCAPE_AFTER = 3


@contextlib.contextmanager
def deferred_signals(raise_after: bool = True,
                     signals: tuple[signal.Signals, ...] = SIGNALS) -> Iterator[list[int]]:
    """Within the block, the given signals are recorded instead of raised.

    Only handlers that raise (:func:`signals_as_interrupts`' and Python's
    own SIGINT handler) are deferred. For the code that writes and prints
    results already computed (and a sweep's store and result, which must
    never disagree on a row): a second
    Ctrl-C while a partial result is being written must not lose it. The
    block yields the list of signals received. When it ends without an
    exception and a signal came, :class:`Interrupted` is raised for the first
    one (unless ``raise_after`` is False: the run is already reported as
    interrupted). The :data:`ESCAPE_AFTER`-th signal is raised at once, so a
    write that hangs (a FIFO nobody reads) can still be stopped.
    Outside the main thread this does nothing.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def record(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if len(received) >= ESCAPE_AFTER:
            raise Interrupted(received[0])

    previous = {sig: signal.getsignal(sig) for sig in signals}
    for sig, handler in previous.items():
        if handler in (_raise, signal.default_int_handler):  # others' handlers are left alone
            signal.signal(sig, record)
    try:
        yield received
    finally:
        for sig, handler in previous.items():
            if signal.getsignal(sig) is record:
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
    if received and raise_after:
        raise Interrupted(received[0])


def mark_partial(payload: Mapping[str, Any], err: Interrupted | None,
                 done: str = "") -> dict[str, Any]:
    """A copy of ``payload`` marked as partial: ``partial``, ``interrupted_by``, ``partial_note``.

    Parameters
    ----------
    payload : mapping
        The JSON object a command would have written.
    err : Interrupted or None
        The interruption (``None``: the payload is complete, returned unmarked
        apart from ``"partial": false``).
    done : str
        What the partial data covers (``"37 of 200 steps"``).
    """
    out = dict(payload)
    out["partial"] = err is not None
    if err is not None:
        out["interrupted_by"] = err.signal_name
        out["partial_note"] = (f"interrupted by {err.signal_name}"
                               + (f"; completed: {done}" if done else "")
                               + "; everything else is missing")
    return out
