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
from hcmpc.config import Config, apply_overrides, load_config, read_toml, resolve_config_path
from hcmpc.config._imports import CodePolicy, current_policy
from hcmpc.controller import HCMPC
from hcmpc.execution.runner import check_scheduler, run as run_tasks
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted
from hcmpc.problem import HCMPCProblem
from hcmpc.progress import progress_callback
from hcmpc.solvers.options import allowed_names, trusted_solver_options
from hcmpc.sweep import document, grid, runner
from hcmpc.sweep.options import SweepOptions
from hcmpc.sweep.recommend import recommend
from hcmpc.sweep.result import ERROR, SKIPPED, SweepResult, SweepRow
from hcmpc.sweep.spec import SweepSpec, Task, caller_environment, caller_limits
from hcmpc.sweep.store import RowSink, SweepStore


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
            policy: CodePolicy) -> tuple[dict[str, Any], Config | None, HCMPCProblem]:
    """Spec fields that describe the family, the config (if any) and the problem."""
    fields: dict[str, Any]
    if isinstance(obj, (str, Path)):
        cfg = load_config(obj, overrides, code_dirs=policy.code_dirs,
                          allow_modules=policy.allow_modules)
        path = resolve_config_path(obj)
        data = read_toml(path)
        data = apply_overrides(data, overrides) if overrides else data
        fields = {"config_data": data, "config_source": str(path),
                  "base_dir": str(path.resolve().parent),
                  "code_dirs": tuple(str(d) for d in policy.code_dirs),
                  "allow_modules": tuple(policy.allow_modules)}
    elif isinstance(obj, Config):
        cfg, fields = obj, {"problem": obj.problem, "config_source": obj.source}
    elif overrides:
        raise ConfigError("overrides", "overrides apply to a configuration file; pass a config "
                                       "path or name, or change the problem itself")
    elif isinstance(obj, HCMPC):
        return ({"problem": obj.problem, "backend": obj.backend, "aux_backend": obj.aux_backend,
                 "backend_options": dict(obj.options)}, None, obj.problem)
    elif isinstance(obj, HCMPCProblem):
        return {"problem": obj}, None, obj
    else:
        raise ConfigError("problem_or_config", (
            f"expected a config path or name, a Config, an HCMPCProblem or an HCMPC controller, "
            f"got {type(obj).__name__}"))
    if cfg.problem is None:
        raise ConfigError("schedule", "sweep varies (N, Ntilde); this config uses a K-segment "
                                      "[[schedule]]")
    fields.update(backend=cfg.solver.backend, aux_backend=cfg.solver.aux_backend,
                  backend_options=dict(cfg.solver.options or {}))
    return fields, cfg, cfg.problem


def _certify_options(cfg: Config | None, options: CertifyOptions | None, mode: str | None,
                     steps: int, changes: Mapping[str, Any]) -> CertifyOptions:
    opts = options if options is not None else (cfg.certify if cfg is not None
                                                 else CertifyOptions())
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


def sweep(problem_or_config: Any, *, N: Any, Ntilde: Any, x0s: Any = None,
          mode: str | None = None, options: CertifyOptions | None = None,
          workers: int | None = None, scheduler: Any = None,
          out: str | Path | None = None, target_alpha: float | None = None,
          certify: bool = True, overrides: Mapping[str, Mapping[str, Any]] | None = None,
          code_dirs: Sequence[str | Path] = (), allow_modules: Sequence[str] = (),
          allow_solver_options: Sequence[str] = (),
          stop_at_convergence: bool = True, resume: bool = True,
          progress: Progress | bool | None = None, **changes: Any) -> SweepResult:
    """Simulate and certify every ``(N, Ntilde)`` of a grid, at every initial state.

    Each row is what ``hcmpc certify`` computes for the pair (same options,
    same report) plus the closed loop from ``x0`` (``J``, solve times).

    Parameters
    ----------
    problem_or_config : str, Path, Config, HCMPCProblem or HCMPC
        A TOML file or built-in config name (``"scalar"``), a loaded config,
        a problem family, or a controller (its backends are used).
    N, Ntilde : int, sequence of int, range or str
        Horizons: ``"6:20"`` (ends included), ``"2:10:2"``, ``"5,6,7"``
        (:func:`hcmpc.sweep.grid.parse_horizons`). Pairs outside
        ``N >= 2, 2 <= Ntilde <= N`` are skipped rows.
    x0s : array_like, optional
        One state or a list of states (default: the config's
        ``[simulation] x0``); see :func:`hcmpc.sweep.grid.x0_grid` for a grid.
    mode : {"a-priori", "a-posteriori"}, optional
        Replaces the options' mode.
    options : CertifyOptions, optional
        Certificate options (default: the config's ``[certify]``).
    workers : int, optional
        Local worker processes (default 1: in this process, no process pool, so
        a script needs no ``if __name__ == "__main__":`` guard; with more, it
        does). This, ``scheduler`` and ``resume`` are the shared
        :class:`~hcmpc.settings.ExecutionOptions` (:mod:`hcmpc.execution`).
    scheduler : str or dask.distributed.Client, optional
        Address (``tcp://host:8786``) or scheduler file of a Dask cluster, or a
        connected ``Client`` (left open); not with ``workers``.
    out : str or Path, optional
        The same files as ``hcmpc sweep --out`` (:mod:`hcmpc.sweep.document`):
        ``FILE.jsonl`` is the JSON-lines store, to which rows are appended as
        they finish; any other name is one JSON document written at the end
        (or on an interrupt, marked partial), its rows streaming to
        ``FILE.rows.jsonl``. Rows already in the store (same problem, settings
        and ``(N, Ntilde, x0, mode)``) are reused unless ``resume=False``;
        error rows are computed again.
    target_alpha : float in (0, 1], optional
        Certified alpha the recommendation must reach (default: any).
    certify : bool
        ``False``: closed loops only.
    overrides : mapping, optional
        Config table -> ``{key: value}`` (as :func:`hcmpc.config.load_config`).
    code_dirs, allow_modules : sequence
        Trust policy of the config's code references (joined with any
        enclosing :func:`~hcmpc.config._imports.code_policy`), passed to
        every worker.
    allow_solver_options : sequence of str
        Solver options that are not data to use anyway (joined with any
        enclosing :func:`~hcmpc.solvers.options.trusting_solver_options`, a
        config's or a controller's own), passed to every worker.
    stop_at_convergence : bool
        Stop each closed loop once ``||x|| <= tol``.
    resume : bool
        Reuse the rows found in ``out``.
    progress : callable or bool, optional
        Called with a :class:`SweepProgress` at the start and after each row;
        ``True`` draws a progress bar on stderr (:mod:`hcmpc.progress`).
    **changes
        Certificate option fields as keywords, as :func:`~hcmpc.certificates.certify`
        takes them and with the names and values of the ``hcmpc sweep`` flags
        (``sigma="auto"``, ``tolerance=1e-5``, ``baseline=False``); they replace
        the options' (or the config's ``[certify]``) values.

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        An invalid argument (named) or configuration.
    Interrupted
        SIGINT/SIGTERM arrived; ``partial`` is the :class:`SweepResult` so
        far (``partial=True``); the rows in ``out`` are kept.
    """
    if progress is not None and not callable(progress):  # progress=True: a bar (hcmpc.progress)
        with progress_callback(progress, "sweep", "sweep") as bar:
            return sweep(problem_or_config, N=N, Ntilde=Ntilde, x0s=x0s, mode=mode,
                         options=options, workers=workers,
                         scheduler=scheduler, out=out, target_alpha=target_alpha,
                         certify=certify, overrides=overrides, code_dirs=code_dirs,
                         allow_modules=allow_modules,
                         allow_solver_options=allow_solver_options,
                         stop_at_convergence=stop_at_convergence, resume=resume, progress=bar,
                         **changes)
    start = time.perf_counter()
    Ns, Nts = grid.parse_horizons("N", N), grid.parse_horizons("Ntilde", Ntilde)
    if "executor" in changes:
        raise ConfigError("executor", "where the rows run is workers=K (local processes; 1: in "
                                      "this process) or scheduler=ADDRESS or a Dask Client")
    run = SweepOptions.of(workers=workers, scheduler=scheduler, out=out,
                          target_alpha=target_alpha, certify=certify, resume=resume,
                          stop_at_convergence=stop_at_convergence)
    policy = current_policy().merged(CodePolicy.make(code_dirs, allow_modules))
    fields, cfg, problem = _family(problem_or_config, overrides, policy)
    steps, tol, warm = ((cfg.simulation.steps, cfg.simulation.tol, cfg.simulation.warm_start)
                        if cfg is not None else (200, 1e-6, True))
    states = _states(x0s, cfg, problem, run.certify)
    trusted = trusted_solver_options() | allowed_names(allow_solver_options) | frozenset(
        getattr(problem_or_config, "allow_solver_options", ()))
    if fields.get("backend_options"):  # refused options: one error now, not one per row
        HCMPC(problem, fields.get("backend"), dict(fields["backend_options"]),
              fields.get("aux_backend"), allow_solver_options=trusted)
    opts = _certify_options(cfg, options, mode, int(steps), changes)
    spec = SweepSpec(
        **fields, allow_solver_options=tuple(sorted(trusted)), steps=int(steps),  # type: ignore[arg-type]
        tol=float(tol), warm_start=bool(warm),
        stop_at_convergence=run.stop_at_convergence,
        certify=opts if run.certify else None,
        limits=caller_limits(), env=caller_environment(),
        log_level=logging.getLogger("hcmpc").getEffectiveLevel())
    rows, order, tasks = _grid(spec, Ns, Nts, states)
    doc, store_path = document.outputs(run.out)
    store = SweepStore(store_path, "out") if store_path is not None else None
    found = store.load() if store is not None and run.execution.resume else {}
    for task in tasks:
        old = found.get(task.key)
        if old is not None and old.get("status") != ERROR:
            rows[task.key] = SweepRow.from_dict(old, reused=True)
    todo = [t for t in tasks if t.key not in rows]
    kind, n_workers = run.kind, run.execution.workers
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

    used = 0
    stop = None
    try:
        used = run_tasks(runner.SWEEP_JOB, spec, todo, on_row, run.execution)
    except KeyboardInterrupt as err:
        stop = interrupted(err)
    finally:
        sink.close()
    result = _result(state, spec, Ns, Nts, states, run.target_alpha, kind, used, start,
                     sink.store if store is not None else None,
                     stop.signal_name if stop is not None else None)
    if doc is not None:
        _write(doc, result, spec, problem, stop)
    if stop is not None:
        raise interrupted(stop, partial=result) from None
    state.report("done")
    return result


def _states(x0s: Any, cfg: Config | None, problem: HCMPCProblem,
            certified: bool) -> tuple[tuple[float, ...], ...]:
    """The initial states (``x0s``, else the config's), inside ``X1`` when certifying."""
    if x0s is None:
        if cfg is None or cfg.simulation.x0 is None:
            raise ConfigError("x0s", "no initial state: give x0s=[...] (or [simulation] x0 in "
                                     "the config)")
        x0s = cfg.simulation.x0
    states = grid.parse_states("x0s", x0s, problem.nx)
    outside = [np.asarray(x) for x in states if not problem.X1.contains(np.asarray(x))]
    if certified and outside:
        raise ConfigError("x0s", (
            f"x0 = {outside[0].tolist()} lies outside X1 (violation "
            f"{problem.X1.violation(outside[0]):.3g}); the certificates assume x0 in X1 "
            "(Assumption 2); choose states inside X1"))
    return states


def _grid(spec: SweepSpec, Ns: tuple[int, ...], Nts: tuple[int, ...],
          states: tuple[tuple[float, ...], ...]) -> tuple[dict[str, SweepRow], list[str],
                                                          list[Task]]:
    """Every row key in grid order, the skipped rows, and the tasks of the others."""
    rows: dict[str, SweepRow] = {}
    order: list[str] = []
    tasks: list[Task] = []
    for n, nt in grid.pairs(Ns, Nts):
        for x0 in states:
            task = spec.task(n, nt, x0)
            order.append(task.key)
            why = grid.skip_reason(n, nt)
            if why:
                rows[task.key] = SweepRow(key=task.key, spec=spec.key, N=n, Ntilde=nt, x0=x0,
                                          mode=spec.mode, status=SKIPPED, message=why)
            else:
                tasks.append(task)
    return rows, order, tasks


def _write(path: Path, result: SweepResult, spec: SweepSpec, problem: HCMPCProblem,
           stop: Interrupted | None) -> None:
    """The JSON document of ``out`` (an interrupted sweep's failure to write it is logged)."""
    from hcmpc.checks import check_control_invariance

    payload = document.document(result, backend=spec.backend, certified=spec.certify is not None,
                                invariance=check_control_invariance(problem).to_dict(),
                                stop=stop)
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


def _result(state: _Tracker, spec: SweepSpec, Ns: tuple[int, ...], Nts: tuple[int, ...],
            states: tuple[tuple[float, ...], ...], target: float | None, kind: str, used: int,
            start: float, store: SweepStore | None, signal_name: str | None) -> SweepResult:
    rows = tuple(state.rows[k] for k in state.order if k in state.rows)
    return SweepResult(
        rows=rows, recommendation=recommend(rows, target), N=Ns, Ntilde=Nts, x0s=states,
        mode=spec.mode, spec=spec.key, source=spec.config_source, computed=state.computed,
        reused=state.reused, skipped=sum(r.status == SKIPPED for r in rows),
        failed=sum(r.status == ERROR for r in rows), executor=kind, workers=used,
        elapsed_s=time.perf_counter() - start, target_alpha=target,
        store=None if store is None else str(store.path), partial=signal_name is not None,
        interrupted_by=signal_name)
