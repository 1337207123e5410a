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
import multiprocessing as mp
import os
import sys
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from threadpoolctl import threadpool_info, threadpool_limits

from hcmpc.exceptions import ExecutionError, one_line
from hcmpc.execution.scheduler import (  # noqa: F401 - the Dask connection, re-exported
    CONNECT_TIMEOUT_S,
    WorkLost,
    check_scheduler,
    connect,
    distributed_module,
    lost,
    probe_scheduler,
    quiet_distributed,
)
from hcmpc.settings.execution import ExecutionOptions

#: a task whose worker died this many times is recorded as an error
MAX_ATTEMPTS = 3
#: modules the forkserver imports once, so that each worker starts without importing them
PRELOAD = ["numpy", "scipy.linalg", "hcmpc.sweep._worker", "hcmpc.certificates",
           "hcmpc.config", "hcmpc.solvers.daqp_"]
#: BLAS/OpenMP threads of each worker (and of the serial loop)
THREADS = 1

OnResult = Callable[[Any], None]
More = Callable[[], Sequence[Any]]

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
        options: ExecutionOptions | None = None, more: More | None = None) -> int:
    """Evaluate every task where ``options`` says; returns the workers used (0: no task).

    ``more()``, when given, is asked for the next round of tasks once every result so
    far is handed on; the rounds run on the same workers until it returns none.

    Raises
    ------
    ExecutionError
        The local worker processes could not start (no result was lost: none was computed).
    ConfigError
        Naming ``scheduler``: no Dask scheduler answers there.
    """
    options = options or ExecutionOptions()
    if not tasks:
        tasks = list(more()) if more is not None else []
        if not tasks:
            return 0
    if options.kind == "serial":
        with threadpool_limits(THREADS):
            _rounds(lambda batch: _loop(
                InlineExecutor(), job, spec, batch, on_result, 1,
                lambda executor, task: executor.submit(job.evaluate, spec, task)), tasks, more)
        return 1
    if options.kind == "process":
        return run_process_pool(job, spec, tasks, options.workers, on_result, more)
    return run_dask(job, spec, tasks, on_result, options.scheduler, more)


def _rounds(loop: Callable[[Sequence[Any]], list[Any]], tasks: Sequence[Any],
            more: More | None) -> list[Any]:
    """``loop`` over ``tasks``, then each round of ``more()``; the tasks a broken pool left."""
    left = loop(tasks)
    while not left and more is not None:
        batch = list(more())
        if not batch:
            break
        left = loop(batch)
    return left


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
                     on_result: OnResult, more: More | None = None) -> int:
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
    size = max(1, workers if more is not None else min(workers, len(pending)))
    started = False
    stalled = 0
    while pending:
        before = set(mp.active_children())
        try:
            pool = ProcessPoolExecutor(max_workers=size if more is not None
                                       else min(size, len(pending)), mp_context=ctx,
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

            left = _rounds(lambda batch: _loop(
                pool, job, spec, batch, on_result, size,
                lambda executor, task: executor.submit(call, job.evaluate, spec, task), died),
                pending, more)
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


def run_dask(job: Job, spec: Any, tasks: Sequence[Any], on_result: OnResult,
             scheduler: Any, more: More | None = None) -> int:
    """Every task on a Dask cluster; returns the number of its workers.

    ``scheduler`` is a connected ``Client`` (left open) or ``tcp://host:port`` or
    a scheduler file (the client made here is closed at the end).

    Raises
    ------
    WorkLost
        A worker or the scheduler was lost with tasks in flight (:func:`lost`): the
        results handed to ``on_result`` before it are all there is; the rest is not
        recorded as failed (a rerun computes it).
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
            if lost(err, client):  # the cluster's fault, not the task's: no result for it
                raise WorkLost(f"the Dask cluster lost the work in flight ({type(err).__name__}"
                               f"{': ' + one_line(err) if str(err) else ''}: a worker or the "
                               "scheduler died or was stopped)") from err
            return job.error(spec, task, f"the Dask task failed: {type(err).__name__}: "
                                         f"{one_line(err)}")

        with quiet_distributed():
            _rounds(lambda batch: _loop(
                executor, job, spec, batch, on_result, len(batch),
                lambda executor, task: executor.submit(
                    call, job.evaluate, shared, task, key=f"{job.prefix}-{task.key}-{run_id}"),
                failed), tasks, more)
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

