"""The Dask side of the engine: a scheduler's address checked before a ``Client`` connects.

``--scheduler`` is ``tcp://host:port`` or the file ``dask scheduler --scheduler-file``
writes; :func:`check_scheduler` reads it and probes the address (a Dask comm answers
with its handshake at once), so that a wrong address is one :class:`ConfigError`
naming ``scheduler`` within :data:`CONNECT_TIMEOUT_S`, not a hang.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import logging
import socket
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError
from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError, ExecutionError, HCMPCError, one_line

#: seconds to reach a Dask scheduler, and to wait for its first worker
CONNECT_TIMEOUT_S = 30
#: most bytes read of a scheduler file (it holds a few hundred)
MAX_SCHEDULER_FILE = 2**20
#: the errors by which ``distributed`` reports lost work rather than a task's own failure
LOST = ("KilledWorker", "CommClosedError", "FutureCancelledError", "FuturesCancelledError",
        "CancelledError", "StreamClosedError")


class WorkLost(ExecutionError):
    """A Dask worker or scheduler was lost with work in flight.

    The results finished before it were handed on (a checkpoint or sweep store holds
    them); the lost work is no result (never a failed unit): a rerun computes it.
    """


def kept(store: Any, done: int, total: int) -> str:
    """What a run lost to a :class:`WorkLost` keeps: ``done`` of ``total`` units, and where."""
    if store is None:
        return (f"{done} of {total} work units had finished (not kept: give a checkpoint file to "
                "keep finished units across such faults); no certificate was computed")
    return (f"{done} of {total} work units had finished and are kept in {store.path}; no "
            "certificate was computed: rerun with the same checkpoint to compute only the rest")


def lost(err: BaseException, client: Any = None) -> bool:
    """Whether ``err`` of a Dask future is the cluster's fault (a lost worker or scheduler)."""
    if isinstance(err, CancelledError) or type(err).__name__ in LOST:
        return True
    return client is not None and getattr(client, "status", "running") not in ("running",
                                                                               "connecting")


@contextlib.contextmanager
def quiet_distributed() -> Iterator[None]:
    """Hold back ``distributed``'s own log lines (tracebacks of a lost worker) while work runs.

    hcmpc reports such a fault once (:class:`WorkLost`); with ``--debug`` (the ``hcmpc``
    logger at DEBUG) they are shown.
    """
    if logging.getLogger("hcmpc").isEnabledFor(logging.DEBUG):
        yield
        return
    names = ["distributed", *(n for n in logging.root.manager.loggerDict
                              if n.startswith("distributed."))]
    saved = {n: logging.getLogger(n).level for n in names}
    for name in names:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)


def _scheduler_address(text: str) -> str:
    """The address of ``--scheduler``: itself, or the ``address`` of a scheduler file."""
    if not Path(text).is_file():
        return text
    try:
        with open(text, "rb") as handle:
            data = json.loads(handle.read(MAX_SCHEDULER_FILE))
        address = data["address"]
        if not isinstance(address, str) or not address:
            raise TypeError("address is not a string")
    except (OSError, ValueError, TypeError, KeyError) as err:
        raise ConfigError("scheduler", f"{text!r} is not a Dask scheduler file (JSON with an "
                                       f"'address', as 'dask scheduler --scheduler-file' "
                                       f"writes): {one_line(err)}") from err
    return address


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Check within ``timeout`` s that ``tcp://host:port`` answers as a Dask scheduler.

    A Dask comm sends its handshake (a framed msgpack message naming its
    ``python`` and ``compression``) as soon as it accepts a connection; a
    server that sends nothing (an HTTP server waits for a request), garbage
    or refuses is reported here, where ``distributed.Client`` may hang or
    fail with an unrelated error. Other schemes (``tls://``) are not probed.

    Raises
    ------
    ConfigError
        Naming ``scheduler``.
    """
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    scheme, sep, rest = address.rpartition("://")
    if sep and scheme != "tcp":
        return
    host, _, port = rest.rpartition(":")
    deadline = time.monotonic() + timeout  # for the whole probe: a slow sender cannot extend it
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)),
                                      timeout=timeout) as sock:
            head = b""
            while len(head) < 64:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("timed out")
                sock.settimeout(left)
                chunk = sock.recv(64 - len(head))
                if not chunk:
                    break
                head += chunk
                if _complete(head):
                    break
    except (OSError, ValueError) as err:  # refused, unroutable, timed out, no port
        why = (f"no answer within {timeout:g} s" if isinstance(err, TimeoutError)
               else one_line(err))
        raise ConfigError("scheduler", f"cannot connect to the Dask scheduler at {address!r}: "
                                       f"{why}; "
                                       "give the tcp://host:port (or --scheduler-file) of a "
                                       "running 'dask scheduler'") from err
    size = int.from_bytes(head[:8], "little") if len(head) >= 8 else 0
    if not (0 < size < 2**20 and b"python" in head):
        raise ConfigError("scheduler", f"{address!r} does not answer as a Dask scheduler (its "
                                       f"first bytes: {head[:16]!r}); give the address of a "
                                       "running 'dask scheduler'")


def _complete(head: bytes) -> bool:
    """Whether ``head`` already shows a Dask handshake (its frame size and ``python``)."""
    return len(head) >= 8 and b"python" in head


def check_scheduler(scheduler: str) -> str:
    """The address of ``scheduler`` (an address or a scheduler file), once it answers as Dask.

    Raises
    ------
    ConfigError
        Naming ``scheduler``: a file that is no scheduler file, or an address
        that does not answer as a Dask scheduler within :data:`CONNECT_TIMEOUT_S`.
    """
    address = _scheduler_address(str(scheduler))
    probe_scheduler(address)
    return address


class OptionalDependencyError(HCMPCError, ImportError):
    """An optional package a feature needs is not installed (the message names the extra)."""


def distributed_module(feature: str = "work on a Dask cluster") -> Any:
    """``dask.distributed``, or an :class:`OptionalDependencyError` naming ``hcmpc[dask]``."""
    try:
        return importlib.import_module("distributed")
    except ModuleNotFoundError as err:
        if err.name is None or not "distributed".startswith(err.name):
            raise
        raise OptionalDependencyError(
            f"{feature} needs the package {err.name!r}, which is not installed; install it with "
            f"pip install 'hcmpc[dask]'") from err


def connect(distributed: Any, scheduler: str) -> Any:
    """A ``Client`` of the scheduler at ``scheduler`` with at least one worker."""
    text = str(scheduler)
    address = check_scheduler(text)
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except Exception as err:  # whatever a wrong server makes it raise
        raise ConfigError("scheduler", (
            f"cannot connect to the Dask scheduler at {text!r}: {one_line(err)}; start one with "
            "'dask scheduler' (and workers with 'dask worker ADDRESS'), then give its address "
            "tcp://host:port or its --scheduler-file")) from err
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as err:
        client.close()
        raise ConfigError("scheduler", (
            f"the Dask scheduler at {text!r} has no workers after {CONNECT_TIMEOUT_S} s; start "
            "some with 'dask worker ADDRESS --nthreads 1'")) from err
    return client
