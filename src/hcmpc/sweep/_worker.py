"""The work done for one row, in whichever process runs it.

Each process (or Dask worker thread) keeps one :class:`WorkerContext` per
spec: the problem family, validated once, and one solver cache shared by every
controller it builds, so each solver (the HC problem of a pair, the auxiliary
``V_M`` and tail problems of the certificates) is built, and for the fast
backends compiled, once per worker rather than once per task. A row never
raises: a failing pair is a row with ``status = "error"`` and its message. Only
an interrupt (SIGINT/SIGTERM in the main process) propagates.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from hcmpc import limits
from hcmpc._io import CurrentStderrHandler
from hcmpc._json import finalize
from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC, SolverCache
from hcmpc.exceptions import one_line
from hcmpc.runspec import RunSpec
from hcmpc.solvers.base import BuiltSolver
from hcmpc.sweep.spec import Task, swept_family
from hcmpc.transcription.layout import StageLayout

#: contexts kept per process (a long-lived Dask worker may see several sweeps)
MAX_CONTEXTS = 2
_CONTEXTS: OrderedDict[tuple[str, int], WorkerContext] = OrderedDict()
_LOCK = threading.Lock()


class RecordingCache(SolverCache):
    """A :class:`~hcmpc.controller.SolverCache` that records which solvers it built."""

    def __init__(self) -> None:
        super().__init__()
        self.built: list[str] = []
        self.build_s = 0.0

    def get(self, key: tuple, make: Callable[[], BuiltSolver]) -> BuiltSolver:
        def build() -> BuiltSolver:
            start = time.perf_counter()
            solver = make()
            self.build_s += time.perf_counter() - start
            self.built.append("/".join(str(part) for part in key))
            return solver

        return super().get(key, build)


class WorkerContext:
    """The problem family of one run and the solvers built for it in this worker."""

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        self.problem = swept_family(spec)  # validated once here; spec.controller reuses it
        self.cache = RecordingCache()
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        if threading.current_thread() is not threading.main_thread():
            self.worker += f":{threading.current_thread().name}"

    def controller(self, N: int, Ntilde: int) -> HCMPC:
        """The controller of ``(N, Ntilde)``, sharing this worker's solver cache."""
        mpc = self.spec.controller(N, Ntilde, cache=self.cache)
        assert isinstance(mpc, HCMPC)
        return mpc


def context(spec: RunSpec) -> WorkerContext:
    """This process's (and thread's) context of ``spec``, built on first use."""
    # the allowance is not part of a row's key (same results) but of what may be built
    key = (spec.key, spec.allow_solver_options, threading.get_ident())
    with _LOCK:
        ctx = _CONTEXTS.get(key)
        if ctx is not None:
            _CONTEXTS.move_to_end(key)
            return ctx
    ctx = WorkerContext(spec)
    with _LOCK:
        _CONTEXTS[key] = ctx
        while len(_CONTEXTS) > MAX_CONTEXTS:
            _CONTEXTS.popitem(last=False)
    return ctx


def initialize(spec: RunSpec) -> None:
    """Initializer of a local worker process: the caller's environment, quiet SIGINT, the context.

    SIGINT is ignored (a Ctrl-C reaches the whole process group; the main
    process decides what happens and ends the workers); SIGTERM ends a worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    env = spec.environment
    for name in [k for k in os.environ if k.startswith("HCMPC_") and k not in env.env]:
        del os.environ[name]
    os.environ.update(env.env)
    logger = logging.getLogger("hcmpc")
    logger.setLevel(env.log_level)
    if not logger.handlers:
        handler = CurrentStderrHandler()
        handler.setLevel(max(env.log_level, logging.WARNING))
        handler.setFormatter(logging.Formatter(f"hcmpc: warning: worker {os.getpid()}: "
                                               "%(message)s"))
        logger.addHandler(handler)
    try:
        context(spec)
    except Exception as err:  # noqa: BLE001 - each task reports it again, as an error row
        logging.getLogger(__name__).debug("worker context failed: %s", one_line(err))


def evaluate(spec: RunSpec, task: Task) -> dict[str, Any]:
    """Simulate and certify one ``(N, Ntilde, x0)``; the row as a JSON-ready dict."""
    start = time.perf_counter()
    row: dict[str, Any] = task.head(spec)
    reasons: dict[str, str] = {}
    ctx: WorkerContext | None = None
    built_before = 0
    try:
        ctx = context(spec)
        built_before = len(ctx.cache.built)
        with limits.using(**spec.environment.limits):
            _compute(ctx, task, row, reasons)
    except (Exception, SystemExit) as err:  # noqa: BLE001 - one failing pair must not lose the others
        row.update(status="error", message=f"{type(err).__name__}: {one_line(err)}")
    row["elapsed_s"] = time.perf_counter() - start
    if ctx is not None:
        row["worker"] = ctx.worker
        row["built"] = ctx.cache.built[built_before:]
    return finalize(row, reasons)


def _compute(ctx: WorkerContext, task: Task, row: dict[str, Any], reasons: dict[str, str]) -> None:
    sim = ctx.spec.simulation
    mpc = ctx.controller(task.N, task.Ntilde)
    x0 = np.asarray(task.x0)
    res = simulate(mpc, x0, sim.steps, tol=sim.tol, warm_start=sim.warm_start,
                   stop_at_convergence=sim.stop_at_convergence)
    # The same closed loop again on the now warm solvers: its solve times are free of one-time
    # set-up costs (a fresh solver's first solves, e.g. DAQP building its active-set recall),
    # which depend on what the worker computed before, not on the pair.
    steady = simulate(mpc, x0, sim.steps, tol=sim.tol, warm_start=sim.warm_start,
                      stop_at_convergence=sim.stop_at_convergence) if res.success else None
    value = res.value_initial if res.values.size else None
    if value is None:
        reasons["value_initial"] = f"not computed: the solve at x0 failed ({res.status})"
    row.update(
        status=res.status, message=res.message, backend=mpc.backend, value_initial=value,
        closed_loop_cost=res.closed_loop_cost, steps=res.steps,
        converged_step=res.converged_step, truncated=res.truncated,
        solve_time_ms=res.solve_time_stats(),
        solve_time_ms_steady={} if steady is None else steady.solve_time_stats(),
        step_time_ms=(res if steady is None else steady).step_time_stats(),
        constraint_violation_max=res.constraint_violation_max, raw_status=res.raw_status,
        problem_size=dict(zip(("variables", "constraints"), StageLayout(mpc.problem.hc()).size(),
                              strict=True)),
    )
    options = ctx.spec.certify_options
    if options is None:
        return
    from hcmpc.certificates import certify

    try:
        report = certify(mpc, options, x0=np.asarray(task.x0))
    except Exception as err:  # noqa: BLE001 - keep the row, record why
        row["certificate"] = None
        reasons["certificate"] = (f"certification failed: {type(err).__name__}: "
                                  f"{one_line(err)}")
        return
    row["certificate"] = report.to_dict()
