"""One runner loop for independent work: in this process, a local process pool, or Dask.

A :class:`Job` names module-level functions (a worker imports them by name);
:func:`run` evaluates every task of it where :class:`~hcmpc.settings.ExecutionOptions`
says and hands each finished result to ``on_result`` in the calling process,
in completion order. The three places are one loop over a
:class:`concurrent.futures.Executor`:

``serial`` (``workers=1``, the default)
    :class:`InlineExecutor`: each task runs in this process when it is
    submitted. No process is started, so a script needs no
    ``if __name__ == "__main__":`` guard.
``process`` (``workers=K > 1``)
    A :class:`~concurrent.futures.ProcessPoolExecutor` (``forkserver`` where
    available, else ``spawn``), one task per worker in flight. Each worker
    runs ``job.initialize`` once. A worker that dies (a crash in a solver, an
    out-of-memory kill) breaks the pool: the tasks in flight are tried again
    in a fresh pool, up to :data:`MAX_ATTEMPTS` times, then recorded as
    errors. A pool whose workers cannot start at all (a script without the
    ``__main__`` guard, a failed spawn) is one :class:`~hcmpc.exceptions.ExecutionError`.
``dask`` (``scheduler=ADDRESS`` or a ``Client``)
    ``Client.get_executor()`` of an existing ``dask.distributed`` cluster: the
    spec is broadcast once, each task is one Dask task.

BLAS and OpenMP thread pools are limited to one thread in every worker and
around the serial loop (:mod:`threadpoolctl`): the work is many small
matrices, where extra BLAS threads only compete with the other workers.

On SIGINT/SIGTERM (:class:`~hcmpc.interrupts.Interrupted` in the main thread)
the pending tasks are cancelled, the local worker processes are terminated
and the interrupt propagates; the results already handed to ``on_result``
are kept.
"""

from __future__ import annotations

import contextlib
import importlib
import itertools
import json
import multiprocessing as mp
import os
import socket
import sys
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_info, threadpool_limits

from hcmpc.exceptions import ConfigError, ExecutionError, HCMPCError, one_line
from hcmpc.settings.execution import ExecutionOptions

#: a task whose worker died this many times is recorded as an error
MAX_ATTEMPTS = 3
#: seconds to reach a Dask scheduler, and to wait for its first worker
CONNECT_TIMEOUT_S = 30
#: most bytes read of a scheduler file (it holds a few hundred)
MAX_SCHEDULER_FILE = 2**20
#: modules the forkserver imports once, so that each worker starts without importing them
PRELOAD = ["numpy", "scipy.linalg", "hcmpc.sweep._worker", "hcmpc.certificates",
           "hcmpc.config", "hcmpc.solvers.daqp_"]
#: BLAS/OpenMP threads of each worker (and of the serial loop)
THREADS = 1

OnResult = Callable[[Any], None]

GUARD_HINT = ('a script that runs work on worker processes must wrap its code in '
              '`if __name__ == "__main__":` (each worker imports the script, which would start '
              'the work again), or use workers=1 (in this process, no guard needed)')


@dataclass(frozen=True)
class Job:
    """What the runner evaluates: module-level functions (a worker imports them by name).

    Attributes
    ----------
    evaluate : callable
        ``evaluate(spec, task) -> result``.
    initialize : callable
        ``initialize(spec)``, once per local worker process.
    error : callable
        ``error(spec, task, message) -> result`` for a task whose worker raised or died.
    prefix : str
        Prefix of the Dask task keys. Tasks need a unique ``key`` string.
    """

    evaluate: Callable[[Any, Any], Any]
    initialize: Callable[[Any], None]
    error: Callable[[Any, Any, str], Any]
    prefix: str


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def blas_threads() -> dict[str, int]:
    """Threads of each BLAS/OpenMP pool loaded in this process (``{"openblas": 2}``)."""
    out: dict[str, int] = {}
    for pool in threadpool_info():
        name = str(pool.get("internal_api") or pool.get("prefix"))
        out[name] = max(out.get(name, 0), int(pool.get("num_threads") or 0))
    return out


def call(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` with the BLAS/OpenMP pools at :data:`THREADS` (what each task runs)."""
    with threadpool_limits(THREADS):
        return fn(*args)


def _worker_start(initialize: Callable[[Any], None], spec: Any) -> None:
    """A local worker's initializer: one BLAS/OpenMP thread, then ``initialize(spec)``."""
    importlib.import_module("numpy")
    threadpool_limits(THREADS)  # kept for the process's life (not used as a context)
    initialize(spec)


def _probe() -> int:
    """A task that only proves a worker started."""
    return os.getpid()


def bootstrapping() -> bool:
    """This process is a worker still importing the main script (``__mp_main__``)."""
    return bool(getattr(mp.current_process(), "_inheriting", False))


class InlineExecutor(Executor):
    """An :class:`~concurrent.futures.Executor` that runs each call when it is submitted.

    An exception of the call is the future's; an interrupt (any
    :class:`BaseException` that is no :class:`Exception`) propagates at once.
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as err:  # noqa: BLE001 - the future carries it, as a pool's would
            future.set_exception(err)
        return future


def run(job: Job, spec: Any, tasks: Sequence[Any], on_result: OnResult,
        options: ExecutionOptions | None = None) -> int:
    """Evaluate every task where ``options`` says; returns the workers used (0: no task).

    Raises
    ------
    ExecutionError
        The local worker processes could not start (no result was lost: none was computed).
    ConfigError
        Naming ``scheduler``: no Dask scheduler answers there.
    """
    options = options or ExecutionOptions()
    if not tasks:
        return 0
    if options.kind == "serial":
        with threadpool_limits(THREADS):
            _loop(InlineExecutor(), job, spec, tasks, on_result, 1,
                  lambda executor, task: executor.submit(job.evaluate, spec, task))
        return 1
    if options.kind == "process":
        return run_process_pool(job, spec, tasks, options.workers, on_result)
    return run_dask(job, spec, tasks, on_result, options.scheduler)


def _loop(executor: Executor, job: Job, spec: Any, tasks: Sequence[Any] | Iterator[Any],
          on_result: OnResult, in_flight: int,
          submit_task: Callable[[Executor, Any], Future[Any]],
          failed: Callable[[Any, BaseException], Any] | None = None) -> list[Any]:
    """Submit ``in_flight`` tasks, hand each result on, refill; returns the tasks to retry.

    ``failed(task, err)`` turns an exception of a task into its result, or
    returns ``None`` to retry the task (and stop submitting: a broken pool).
    """
    queue = iter(tasks)
    running: dict[Future[Any], Any] = {}
    retry: list[Any] = []
    broken = False

    def submit(task: Any) -> bool:
        nonlocal broken
        try:
            running[submit_task(executor, task)] = task
            return True
        except BrokenProcessPool:  # a worker died since the last result arrived
            broken = True
            retry.append(task)  # not started: no attempt counted
            return False

    for task in itertools.islice(queue, in_flight):
        if not submit(task):
            break
    while running:
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in finished:
            task = running.pop(future)
            try:
                result = future.result()
            except (Exception, SystemExit) as err:  # noqa: BLE001 - a task's failure is its result
                result = failed(task, err) if failed is not None else job.error(
                    spec, task, f"{type(err).__name__}: {one_line(err)}")
                if result is None:
                    broken = True
                    retry.append(task)
                    continue
            on_result(result)
        for task in itertools.islice(queue, 0 if broken else len(finished)):
            if not submit(task):
                break
    return retry + list(queue)


def _context() -> Any:
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    return mp.get_context("spawn")  # pragma: no cover - not POSIX


def _terminate(pool: ProcessPoolExecutor, before: set[Any]) -> None:
    """End this pool's worker processes now, then the pool (its queued tasks are dropped).

    The workers go first: with at most one task per worker in flight, nothing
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


def _cannot_start(err: BaseException) -> ExecutionError:
    main = sys.modules.get("__main__")
    script = getattr(main, "__file__", None)
    where = f" (the main script is {script})" if script else ""
    return ExecutionError(f"the local worker processes could not start: {one_line(err)}{where}; "
                          f"{GUARD_HINT}")


def run_process_pool(job: Job, spec: Any, tasks: Sequence[Any], workers: int,
                     on_result: OnResult) -> int:
    """Every task on a local pool of ``workers`` processes; returns the pool size.

    Raises
    ------
    ExecutionError
        The pool's workers died before any of them ran a task (a script
        without the ``__main__`` guard, a spawn failure), or this process is
        itself such a worker importing the script.
    """
    if bootstrapping():
        raise ExecutionError(f"a worker process importing the main script tried to start "
                             f"worker processes of its own; {GUARD_HINT}")
    ctx = _context()
    attempts: Counter[str] = Counter()
    pending = list(tasks)
    size = max(1, min(workers, len(pending)))
    started = False
    stalled = 0
    while pending:
        before = set(mp.active_children())
        try:
            pool = ProcessPoolExecutor(max_workers=min(size, len(pending)), mp_context=ctx,
                                       initializer=_worker_start,
                                       initargs=(job.initialize, spec))
        except (OSError, RuntimeError) as err:
            raise _cannot_start(err) from err
        try:
            if not started:  # one probe: a pool that cannot start is one error, not one per task
                try:
                    pool.submit(_probe).result()
                except (BrokenProcessPool, OSError, RuntimeError) as err:
                    _terminate(pool, before)
                    raise _cannot_start(err) from err
                started = True

            def died(task: Any, err: BaseException) -> Any:
                if not isinstance(err, BrokenProcessPool):
                    return job.error(spec, task, f"{type(err).__name__}: {one_line(err)}")
                attempts[task.key] += 1
                if attempts[task.key] < MAX_ATTEMPTS:
                    return None
                return job.error(spec, task, (
                    f"the worker process computing this task died {MAX_ATTEMPTS} times (a "
                    f"crash in a solver or an out-of-memory kill?): {one_line(err)}"))

            left = _loop(pool, job, spec, pending, on_result, size,
                         lambda executor, task: executor.submit(call, job.evaluate, spec, task),
                         died)
        except BaseException:
            _terminate(pool, before)
            raise
        pool.shutdown(wait=True)
        stalled = stalled + 1 if len(left) == len(pending) else 0  # a pool that ran nothing
        pending = left
        if stalled >= MAX_ATTEMPTS:
            for task in pending:
                on_result(job.error(spec, task, f"the worker pool failed to start {MAX_ATTEMPTS} "
                                                "times"))
            pending = []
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


def run_dask(job: Job, spec: Any, tasks: Sequence[Any], on_result: OnResult,
             scheduler: Any) -> int:
    """Every task on a Dask cluster; returns the number of its workers.

    ``scheduler`` is a connected ``Client`` (left open) or ``tcp://host:port`` or
    a scheduler file (the client made here is closed at the end).
    """
    distributed = distributed_module()
    own = not hasattr(scheduler, "submit")
    client = connect(distributed, scheduler) if own else scheduler
    executor = None
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        shared = client.scatter(spec, broadcast=True, hash=False)
        executor = client.get_executor(pure=False)
        run_id = uuid.uuid4().hex[:8]

        def failed(task: Any, err: BaseException) -> Any:
            return job.error(spec, task, f"the Dask task failed: {type(err).__name__}: "
                                         f"{one_line(err)}")

        _loop(executor, job, spec, tasks, on_result, len(tasks),
              lambda executor, task: executor.submit(
                  call, job.evaluate, shared, task, key=f"{job.prefix}-{task.key}-{run_id}"),
              failed)
    except BaseException:
        if executor is not None:
            with contextlib.suppress(Exception):
                executor.shutdown(wait=False)  # cancels what is left
        raise
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
    return workers

