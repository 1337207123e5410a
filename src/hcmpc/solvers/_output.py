"""Solver logs on stderr, never on stdout: one file-descriptor redirect around compiled code.

IPOPT (``print_level``, its banner), fatrop (``print_level``) and OSQP
(``verbose``, its settings errors) print from C with ``printf``, that is to
file descriptor 1, whatever Python's ``sys.stdout`` is: ``hcmpc simulate
--json`` then wrote a log before its JSON document. :func:`solver_output_to_stderr`
points descriptor 1 at descriptor 2 while a solver is built or runs, flushes
C's buffered output before pointing it back, and restores it on exit (also when
the solve raises). It does nothing when stdout already is stderr's file, when
either descriptor is closed, or outside the main thread (a worker's solve is
wrapped by the main thread that waits for it).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import threading
from collections.abc import Iterator

try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(None)
except OSError:  # pragma: no cover - no C library to flush (not on Linux or macOS)
    _LIBC = None
_depth = 0


def _flush_c() -> None:
    """Flush every C ``FILE`` stream (printf's buffer of the solvers)."""
    if _LIBC is not None:
        _LIBC.fflush(None)


@contextlib.contextmanager
def solver_output_to_stderr() -> Iterator[None]:
    """Within the block, what is written to file descriptor 1 goes to descriptor 2."""
    global _depth
    if _depth or threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
        _flush_c()
        saved = os.dup(1)
    except (OSError, ValueError):  # a closed descriptor or stream: leave everything alone
        yield
        return
    try:
        os.dup2(2, 1)
    except OSError:
        os.close(saved)
        yield
        return
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        _flush_c()
        os.dup2(saved, 1)
        os.close(saved)
