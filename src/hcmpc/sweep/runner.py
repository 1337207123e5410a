"""Where the rows of a sweep are computed: in-process, a local process pool, or a Dask cluster.

All three run :func:`hcmpc.sweep._worker.evaluate` on one
:class:`~hcmpc.sweep.spec.Task` at a time and hand each finished row to
``on_row`` in the calling process (which streams it to the store), in
completion order. The same executors run other independent work given as a
:class:`Job` (the global certification's work units,
:mod:`hcmpc.certificates.execution`).

``serial``
    In the calling process, one row after another.
``process``
    A :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` where
    available, else ``spawn``): no server needed. Each worker process
    validates the problem once and keeps its solver cache for every row it
    computes. A worker that dies (a crash in a solver, an out-of-memory kill)
    breaks the pool: the rows in flight are tried again in a fresh pool, up to
    :data:`MAX_ATTEMPTS` times, then recorded as errors.
``dask``
    An existing ``dask.distributed`` cluster (``scheduler`` address or
    scheduler file, or a ``Client``): the spec is broadcast once, each row is
    one task; a worker keeps its context (and solvers) across tasks.

On SIGINT/SIGTERM (:class:`~hcmpc.interrupts.Interrupted` in the main
thread) the pending rows are cancelled, the local worker processes are
terminated, and the interrupt propagates; rows already handed to ``on_row``
are kept.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import multiprocessing as mp
import os
import socket
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError, one_line
from hcmpc.sweep._worker import evaluate, initialize
from hcmpc.sweep.dependencies import optional
from hcmpc.sweep.result import ERROR
from hcmpc.sweep.spec import SweepSpec, Task

#: a row whose worker died this many times is recorded as an error
MAX_ATTEMPTS = 3
#: seconds to reach a Dask scheduler, and to wait for its first worker
CONNECT_TIMEOUT_S = 30
#: most bytes read of a scheduler file (it holds a few hundred)
MAX_SCHEDULER_FILE = 2**20
#: modules the forkserver imports once, so that each worker starts without importing them
PRELOAD = ["hcmpc.sweep._worker", "hcmpc.certificates", "hcmpc.config", "hcmpc.solvers.daqp_"]

OnRow = Callable[[dict[str, Any]], None]


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def error_row(spec: SweepSpec, task: Task, message: str) -> dict[str, Any]:
    """The row of a task that produced no result."""
    return {"key": task.key, "spec": spec.key, "N": task.N, "Ntilde": task.Ntilde,
            "x0": list(task.x0), "mode": spec.mode, "status": ERROR, "message": message}


@dataclass(frozen=True)
class Job:
    """What the executors run: module-level functions (a worker imports them by name).

    Attributes
    ----------
    evaluate : callable
        ``evaluate(spec, task) -> row``.
    initialize : callable
        ``initialize(spec)``, once per worker process.
    error : callable
        ``error(spec, task, message) -> row`` for a task whose worker raised or died.
    prefix : str
        Prefix of the Dask task keys. Tasks need a unique ``key`` string.
    """

    evaluate: Callable[[Any, Any], Any]
    initialize: Callable[[Any], None]
    error: Callable[[Any, Any, str], Any]
    prefix: str


#: the sweep's rows
SWEEP_JOB = Job(evaluate, initialize, error_row, "hcmpc-sweep")


def run_serial(spec: Any, tasks: Sequence[Any], on_row: OnRow, job: Job = SWEEP_JOB) -> int:
    """Every row in this process; returns 1 (the number of workers)."""
    for task in tasks:
        on_row(job.evaluate(spec, task))
    return 1


def _context() -> Any:
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    return mp.get_context("spawn")  # pragma: no cover - not POSIX


def _terminate(pool: ProcessPoolExecutor, before: set[Any]) -> None:
    """End this pool's worker processes now, then the pool (its queued rows are dropped).

    The workers go first: with at most one row per worker in flight, nothing
    is left for the pool's feeder thread to send while its pipes close.
    """
    ours = [p for p in mp.active_children() if p not in before]
    for proc in ours:
        with contextlib.suppress(OSError):
            proc.terminate()
    for proc in ours:
        proc.join(timeout=5)
        if proc.is_alive():  # pragma: no cover - a worker ignoring SIGTERM
            proc.kill()
            proc.join(timeout=5)
    pool.shutdown(wait=True, cancel_futures=True)


def run_process_pool(spec: Any, tasks: Sequence[Any], workers: int,
                     on_row: OnRow, job: Job = SWEEP_JOB) -> int:
    """Every row on a local pool of ``workers`` processes; returns the pool size."""
    ctx = _context()
    attempts: Counter[str] = Counter()
    pending = list(tasks)
    size = max(1, min(workers, len(pending)))
    while pending:
        before = set(mp.active_children())
        pool = ProcessPoolExecutor(max_workers=min(size, len(pending)), mp_context=ctx,
                                   initializer=job.initialize, initargs=(spec,))
        retry: list[Task] = []
        failed: list[Task] = []
        queue = iter(pending)
        running: dict[Future[dict[str, Any]], Task] = {}
        broken = False
        try:
            for task in itertools.islice(queue, size):  # one row per worker in flight
                try:
                    running[pool.submit(job.evaluate, spec, task)] = task
                except BrokenProcessPool:  # a worker died while the pool started
                    broken = True
                    attempts[task.key] += 1  # counted: a pool that never starts ends
                    (retry if attempts[task.key] < MAX_ATTEMPTS else failed).append(task)
                    break
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    task = running.pop(future)
                    try:
                        row = future.result()
                    except BrokenProcessPool as err:
                        broken = True  # every row in flight fails; no more submissions here
                        attempts[task.key] += 1
                        if attempts[task.key] < MAX_ATTEMPTS:
                            retry.append(task)
                            continue
                        row = job.error(spec, task, (
                            f"the worker process computing this row died {MAX_ATTEMPTS} "
                            f"times (a crash in a solver or an out-of-memory kill?): "
                            f"{one_line(err)}"))
                    except (Exception, SystemExit) as err:  # noqa: BLE001 - e.g. an unpicklable result
                        row = job.error(spec, task, f"{type(err).__name__}: {one_line(err)}")
                    on_row(row)
                for task in itertools.islice(queue, 0 if broken else len(finished)):
                    try:
                        running[pool.submit(job.evaluate, spec, task)] = task
                    except BrokenProcessPool:  # a worker died since the last result arrived
                        broken = True
                        retry.append(task)  # not started: no attempt counted
                        break
        except BaseException:
            _terminate(pool, before)
            raise
        pool.shutdown(wait=True)
        for task in failed:
            on_row(job.error(spec, task, f"the worker pool failed to start {MAX_ATTEMPTS} times"))
        pending = retry + list(queue)
    return size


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
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)),
                                      timeout=timeout) as sock:
            sock.settimeout(timeout)
            head = b""
            while len(head) < 64:
                chunk = sock.recv(64 - len(head))
                if not chunk:
                    break
                head += chunk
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


def _client(distributed: Any, scheduler: str) -> Any:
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


def run_dask(spec: Any, tasks: Sequence[Any], on_row: OnRow, *,
             client: Any = None, scheduler: str | None = None, job: Job = SWEEP_JOB) -> int:
    """Every row on a Dask cluster; returns the number of its workers.

    Parameters
    ----------
    client : dask.distributed.Client, optional
        A connected client (left open).
    scheduler : str, optional
        ``tcp://host:port`` or a scheduler file, when no client is given (the
        client made here is closed at the end).
    """
    distributed = optional("distributed", "dask", "a sweep on a Dask cluster")
    own = client is None
    if own:
        if scheduler is None:
            raise ConfigError("scheduler", "the dask executor needs a scheduler address or a "
                                           "Client")
        client = _client(distributed, scheduler)
    futures: list[Any] = []
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        shared = client.scatter(spec, broadcast=True, hash=False)
        run = uuid.uuid4().hex[:8]
        futures = [client.submit(job.evaluate, shared, task, key=f"{job.prefix}-{task.key}-{run}",
                                 pure=False) for task in tasks]
        by_key = {future.key: task for future, task in zip(futures, tasks)}
        for future in distributed.as_completed(futures):
            task = by_key[future.key]
            try:
                row = future.result()
            except Exception as err:  # noqa: BLE001 - a lost task is an error row, not a lost sweep
                row = job.error(spec, task, f"the Dask task failed: {type(err).__name__}: "
                                            f"{one_line(err)}")
            on_row(row)
            future.release()
    except BaseException:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(futures)
        raise
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
    return workers
