"""``hcmpc.sweep``: evaluate a grid of ``(N, Ntilde)`` (and initial states) and recommend a pair."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc._validate import as_string
from hcmpc.settings.certify import MODES, CertifyOptions
from hcmpc.config import Config, load_config
from hcmpc.config._imports import CodePolicy, current_policy
from hcmpc.controller import HCMPC
from hcmpc.execution.runner import WorkLost, check_scheduler, run as run_tasks
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted
from hcmpc.problem import HCMPCProblem
from hcmpc.progress import progress_callback
from hcmpc.runspec import RunSpec, WorkerEnvironment
from hcmpc.solvers.options import allowed_names, trusted_solver_options
from hcmpc.sweep import document, grid, runner
from hcmpc.sweep.options import SweepOptions
from hcmpc.sweep.recommend import recommend
from hcmpc.sweep.result import ERROR, SKIPPED, SweepResult, SweepRow
from hcmpc.sweep.spec import Task, swept_family
from hcmpc.sweep.store import RowCheck, RowSink, SweepStore


@dataclass(frozen=True)
class SweepProgress:
    """What a progress callback receives after each finished row (and once at the start).

    Attributes
    ----------
    stage : str
        ``"start"`` (``reused`` rows were read from the store), ``"row"`` or ``"done"``.
    executor : str
        ``serial``, ``process`` or ``dask``.
    workers : int
        Local worker processes (``serial``: 1; ``dask``: the CPU count here, the
        cluster decides).
    rows_done, rows_total : int
        Rows with a result (reused ones included), and all rows to evaluate
        (skipped pairs, outside the HC-MPC family, are not counted).
    pairs_done, pairs_total : int
        ``(N, Ntilde)`` pairs whose every state has a result, and all pairs to evaluate.
    computed, reused : int
        Rows computed by this run so far, and rows read back from the store.
    elapsed_s : float
    eta_s : float or None
        Estimated seconds left (from this run's rate; ``None`` before the first row).
    row : SweepRow or None
        The row just finished.
    """

    stage: str
    executor: str
    workers: int
    rows_done: int
    rows_total: int
    pairs_done: int
    pairs_total: int
    computed: int
    reused: int
    elapsed_s: float
    eta_s: float | None = None
    row: SweepRow | None = None


Progress = Callable[[SweepProgress], None]


def _family(obj: Any, overrides: Mapping[str, Mapping[str, Any]] | None,
            policy: CodePolicy) -> RunSpec:
    """The run ``obj`` describes (a config file is read and validated here, once)."""
    if isinstance(obj, (str, Path)):
        run = load_config(obj, overrides, code_dirs=policy.code_dirs,
                          allow_modules=policy.allow_modules).run
    elif isinstance(obj, Config):
        run = obj.run
    elif overrides:
        raise ConfigError("overrides", "overrides apply to a configuration file; pass a config "
                                       "path or name, or change the problem itself")
    elif isinstance(obj, RunSpec):
        run = obj
    elif isinstance(obj, HCMPC):
        return RunSpec.of_controller(obj)
    elif isinstance(obj, HCMPCProblem):
        return RunSpec.of_problem(obj)
    else:
        raise ConfigError("problem_or_config", (
            f"expected a config path or name, a Config, a RunSpec, an HCMPCProblem or an HCMPC "
            f"controller, got {type(obj).__name__}"))
    swept_family(run)
    return run


def _certify_options(base: CertifyOptions | None, options: CertifyOptions | None,
                     mode: str | None, steps: int, changes: Mapping[str, Any]) -> CertifyOptions:
    opts = options if options is not None else (base if base is not None else CertifyOptions())
    if not isinstance(opts, CertifyOptions):
        raise ConfigError("options", f"expected CertifyOptions, got {type(opts).__name__}")
    if mode is not None:
        opts = opts.replace(mode=as_string("mode", mode, MODES))
    if "steps" in changes:
        raise ConfigError("steps", "a sweep's closed-loop steps are the config's [simulation] "
                                   "steps: overrides={'simulation': {'steps': K}} (hcmpc sweep "
                                   "--steps K)")
    opts = opts.replace(**changes) if changes else opts
    return opts if opts.steps is not None else opts.replace(steps=steps)


def sweep_run(problem_or_config: Any, *, mode: str | None = None,
              options: CertifyOptions | None = None, certify: bool = True,
              overrides: Mapping[str, Mapping[str, Any]] | None = None,
              code_dirs: Sequence[str | Path] = (), allow_modules: Sequence[str] = (),
              allow_solver_options: Sequence[str] = (),
              stop_at_convergence: bool | None = None, **changes: Any) -> RunSpec:
    """The :class:`~hcmpc.runspec.RunSpec` every row of :func:`sweep` runs (same arguments).

    A config file is read and validated once, here; the spec carries its data
    (workers validate it again, under the same trust policy) and every
    setting. For a ``RunSpec`` argument its own settings hold: ``certify=False``
    drops its certificates, ``stop_at_convergence`` (not ``None``) replaces its
    ``[simulation]`` value, ``mode``, ``options`` and ``**changes`` replace its
    certificate options. The caller's limits, ``HCMPC_*`` environment and log
    level travel with it (not part of its key).
    """
    if "executor" in changes:
        raise ConfigError("executor", "where the rows run is workers=K (local processes; 1: in "
                                      "this process) or scheduler=ADDRESS or a Dask Client")
    policy = current_policy().merged(CodePolicy.make(code_dirs, allow_modules))
    given = problem_or_config
    if isinstance(given, RunSpec) and (code_dirs or allow_modules):
        raise ConfigError("code_dirs", "a RunSpec carries the trust policy it was validated "
                                       "under; give code_dirs and allow_modules to load_config")
    spec = _family(given, overrides, policy)
    trusted = (trusted_solver_options() | allowed_names(allow_solver_options)
               | frozenset(spec.allow_solver_options))
    spec = spec.replace(allow_solver_options=tuple(sorted(trusted)))
    if spec.solver.options:  # refused options: one error now, not one per row
        spec.controller()
    own = isinstance(given, RunSpec)
    sim = spec.simulation
    if stop_at_convergence is not None:
        sim = sim.replace(stop_at_convergence=stop_at_convergence)
    opts: CertifyOptions | None = _certify_options(spec.certify, options, mode, int(sim.steps),
                                                   changes)
    if not certify or (own and spec.certify is None and options is None and mode is None
                       and not changes):
        opts = None
    sources = dict(spec.sources)
    sources.update({f"certify.{k}": "override" for k in (*changes, *(["mode"] if mode else []))})
    return spec.replace(simulation=sim, certify=opts,
                        environment=WorkerEnvironment.of_caller(), sources=sources)


def sweep(problem_or_config: Any, *, N: Any, Ntilde: Any, x0s: Any = None,
          mode: str | None = None, options: CertifyOptions | None = None,
          workers: int | None = None, scheduler: Any = None,
          out: str | Path | None = None, target_alpha: float | None = None,
          certify: bool = True, overrides: Mapping[str, Mapping[str, Any]] | None = None,
          code_dirs: Sequence[str | Path] = (), allow_modules: Sequence[str] = (),
          allow_solver_options: Sequence[str] = (),
          stop_at_convergence: bool | None = None, resume: bool | None = None,
          progress: Progress | bool | None = None, **changes: Any) -> SweepResult:
    """Simulate and certify every ``(N, Ntilde)`` of a grid, at every initial state.

    Each row is what ``hcmpc certify`` computes for the pair (same options,
    same report) plus the closed loop from ``x0`` (``J``, solve times).

    Parameters
    ----------
    problem_or_config : str, Path, Config, RunSpec, HCMPCProblem or HCMPC
        A TOML file or built-in config name (``"scalar"``; read once, here), a
        loaded config, a run (:class:`~hcmpc.runspec.RunSpec`, e.g. from
        :func:`sweep_run`: its settings hold), a problem family, or a
        controller (its backends are used).
    N, Ntilde, out, target_alpha, certify
        The grid and the outputs: the fields of :class:`~hcmpc.sweep.options.SweepOptions`
        (the same declarations as the ``hcmpc sweep`` flags). ``out`` names the same
        files as ``hcmpc sweep --out`` (:mod:`hcmpc.sweep.document`); rows already in
        its store (same run and ``(N, Ntilde, x0, mode)``) are reused unless
        ``resume=False``; error rows are computed again.
    workers, scheduler, resume
        Where the rows are computed: :class:`~hcmpc.settings.ExecutionOptions`, shared
        with ``hcmpc certify`` (``workers=1``, the default, computes in this process, so
        a script needs no ``if __name__ == "__main__":`` guard; with more it does).
    x0s : array_like, optional
        One state or a list of states (default: the config's
        ``[simulation] x0``); see :func:`hcmpc.sweep.grid.x0_grid` for a grid.
    mode, options, overrides, code_dirs, allow_modules, allow_solver_options, **changes
        The run, as :func:`sweep_run` builds it: the certificate mode and options
        (default: the config's ``[certify]``; ``**changes`` are its fields by name, as the
        ``hcmpc sweep`` flags: ``sigma="auto"``, ``baseline=False``), config overrides and
        the trust policy passed to every worker.
    stop_at_convergence : bool, optional
        Replaces the run's ``[simulation] stop_at_convergence``.
    progress : callable or bool, optional
        Called with a :class:`SweepProgress` at the start and after each row (``True``:
        a progress bar on stderr, :mod:`hcmpc.progress`).

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        An invalid argument (named) or configuration.
    ExecutionError
        A pool of worker processes could not start (the message says the fix).
    Interrupted
        SIGINT/SIGTERM arrived; ``partial`` is the :class:`SweepResult` so
        far (``partial=True``); the rows in ``out`` are kept.
    """
    if progress is not None and not callable(progress):  # progress=True: a bar (hcmpc.progress)
        with progress_callback(progress, "sweep", "sweep") as bar:
            return sweep(problem_or_config, N=N, Ntilde=Ntilde, x0s=x0s, mode=mode,
                         options=options, workers=workers, scheduler=scheduler, out=out,
                         target_alpha=target_alpha, certify=certify, overrides=overrides,
                         code_dirs=code_dirs, allow_modules=allow_modules,
                         allow_solver_options=allow_solver_options,
                         stop_at_convergence=stop_at_convergence, resume=resume, progress=bar,
                         **changes)
    start = time.perf_counter()
    run = SweepOptions.of(N=N, Ntilde=Ntilde, workers=workers, scheduler=scheduler, out=out,
                          target_alpha=target_alpha, certify=certify, resume=resume)
    spec = sweep_run(problem_or_config, mode=mode, options=options, certify=run.certify,
                     overrides=overrides, code_dirs=code_dirs, allow_modules=allow_modules,
                     allow_solver_options=allow_solver_options,
                     stop_at_convergence=stop_at_convergence, **changes)
    problem = spec.hc_problem
    assert problem is not None
    states = _states(x0s, spec, problem, spec.certify is not None)
    return _evaluate(spec, run, problem, states, progress, start)


def _evaluate(spec: RunSpec, run: SweepOptions, problem: HCMPCProblem,
              states: tuple[tuple[float, ...], ...], progress: Progress | None,
              start: float) -> SweepResult:
    """Every row of the grid: reused from the store, or computed by the execution engine."""
    rows, order, tasks = _grid(spec, run.N, run.Ntilde, states)
    doc, store_path = document.outputs(run.out)
    store = SweepStore(store_path, "out") if store_path is not None else None
    check = RowCheck(tasks, spec.key, spec.mode)
    found = store.load(check=check) if store is not None and run.execution.resume else {}
    for task in tasks:
        old = found.get(task.key)
        if old is not None and old.get("status") != ERROR:
            rows[task.key] = SweepRow.from_dict(old, reused=True)
    todo = [t for t in tasks if t.key not in rows]
    kind, n_workers = run.kind, run.execution.workers
    if kind != "serial":  # the largest problems first, so that the last to finish are short
        todo.sort(key=lambda t: (-t.N, -t.Ntilde))
    if kind == "dask" and isinstance(run.execution.scheduler, str) and todo:
        check_scheduler(run.execution.scheduler)  # before the first progress line
    state = _Tracker(order, rows, [t.key for t in tasks], len(states), progress,
                     len(tasks) - len(todo), kind,
                     1 if kind == "serial" else min(n_workers, max(1, len(todo))))
    state.report("start")
    sink = RowSink(store)

    def on_row(data: dict[str, Any]) -> None:
        with deferred_signals():  # the store and the result never disagree on a row
            sink.append(data)
            state.add(SweepRow.from_dict(data))

    used, stop = 0, None
    try:
        used = run_tasks(runner.SWEEP_JOB, spec, todo, on_row, run.execution)
    except KeyboardInterrupt as err:
        stop = interrupted(err)
    except WorkLost as err:  # the lost rows are no error rows: a rerun computes them
        where = (f"kept in {sink.store.path}" if sink.store is not None else
                 "not kept (give --out FILE.jsonl to keep finished rows across such faults)")
        raise WorkLost(f"{err}; {state.computed + state.reused} of {len(tasks)} rows had "
                       f"finished, {where}: rerun to compute only the rest") from None
    finally:
        sink.close()
    result = _result(state, spec, run.N, run.Ntilde, states, run.target_alpha, kind, used,
                     start, sink.store if store is not None else None,
                     stop.signal_name if stop is not None else None)
    if doc is not None:
        _write(doc, result, spec, problem, stop)
    if stop is not None:
        raise interrupted(stop, partial=result) from None
    state.report("done")
    return result


def _states(x0s: Any, spec: RunSpec, problem: HCMPCProblem,
            certified: bool) -> tuple[tuple[float, ...], ...]:
    """The initial states (``x0s``, else the config's), inside ``X1`` when certifying."""
    if x0s is None:
        if spec.simulation.x0 is None:
            raise ConfigError("x0s", "no initial state: give x0s=[...] (or [simulation] x0 in "
                                     "the config)")
        x0s = spec.simulation.x0
    states = grid.parse_states("x0s", x0s, problem.nx)
    outside = [np.asarray(x) for x in states if not problem.X1.contains(np.asarray(x))]
    if certified and outside:
        raise ConfigError("x0s", (
            f"x0 = {outside[0].tolist()} lies outside X1 (violation "
            f"{problem.X1.violation(outside[0]):.3g}); the certificates assume x0 in X1 "
            "(Assumption 2); choose states inside X1"))
    return states


def _grid(spec: RunSpec, Ns: tuple[int, ...], Nts: tuple[int, ...],
          states: tuple[tuple[float, ...], ...]) -> tuple[dict[str, SweepRow], list[str],
                                                          list[Task]]:
    """Every row key in grid order, the skipped rows, and the tasks of the others."""
    rows: dict[str, SweepRow] = {}
    order: list[str] = []
    tasks: list[Task] = []
    for n, nt in grid.pairs(Ns, Nts):
        for x0 in states:
            task = Task.of(spec, n, nt, x0)
            order.append(task.key)
            why = grid.skip_reason(n, nt)
            if why:
                rows[task.key] = SweepRow(key=task.key, spec=spec.key, N=n, Ntilde=nt, x0=x0,
                                          mode=spec.mode, status=SKIPPED, message=why)
            else:
                tasks.append(task)
    return rows, order, tasks


def _write(path: Path, result: SweepResult, spec: RunSpec, problem: HCMPCProblem,
           stop: Interrupted | None) -> None:
    """The JSON document of ``out`` (an interrupted sweep's failure to write it is logged)."""
    from hcmpc.checks import check_control_invariance

    payload = document.document(result, backend=spec.solver.backend,
                                certified=spec.certify is not None,
                                invariance=check_control_invariance(problem).to_dict(),
                                stop=stop, settings=spec.settings_dict())
    try:
        document.write_document(path, payload)
    except HCMPCError as err:
        if stop is None:
            raise
        logging.getLogger(__name__).warning("%s", err)


class _Tracker:
    """Rows by key, counts and the progress callback."""

    def __init__(self, order: list[str], rows: dict[str, SweepRow], valid: list[str],
                 n_states: int, progress: Progress | None, reused: int, kind: str,
                 workers: int) -> None:
        self.order, self.rows, self.progress = order, rows, progress
        self.valid = set(valid)
        self.kind, self.workers = kind, workers
        self.n_states, self.reused, self.computed = n_states, reused, 0
        self.pairs_total = len(valid) // max(1, n_states)
        self.start = time.perf_counter()
        self.left = len(valid) - reused

    def add(self, row: SweepRow) -> None:
        self.rows[row.key] = row
        self.computed += 1
        self.report("row", row)

    def report(self, stage: str, row: SweepRow | None = None) -> None:
        if self.progress is None:
            return
        elapsed = time.perf_counter() - self.start
        remaining = self.left - self.computed
        eta = elapsed / self.computed * remaining if self.computed else None
        per_pair: dict[tuple[int, int], int] = {}
        for key, r in self.rows.items():
            if key in self.valid:
                per_pair[(r.N, r.Ntilde)] = per_pair.get((r.N, r.Ntilde), 0) + 1
        done = sum(1 for c in per_pair.values() if c >= self.n_states)
        self.progress(SweepProgress(stage, self.kind, self.workers, self.reused + self.computed,
                                    len(self.valid), done,
                                    self.pairs_total, self.computed, self.reused, elapsed, eta,
                                    row))


def _result(state: _Tracker, spec: RunSpec, Ns: tuple[int, ...], Nts: tuple[int, ...],
            states: tuple[tuple[float, ...], ...], target: float | None, kind: str, used: int,
            start: float, store: SweepStore | None, signal_name: str | None) -> SweepResult:
    rows = tuple(state.rows[k] for k in state.order if k in state.rows)
    return SweepResult(
        rows=rows, recommendation=recommend(rows, target), N=Ns, Ntilde=Nts, x0s=states,
        mode=spec.mode, spec=spec.key, source=spec.source, computed=state.computed,
        reused=state.reused, skipped=sum(r.status == SKIPPED for r in rows),
        failed=sum(r.status == ERROR for r in rows), executor=kind, workers=used,
        elapsed_s=time.perf_counter() - start, target_alpha=target,
        store=None if store is None else str(store.path), partial=signal_name is not None,
        interrupted_by=signal_name)
