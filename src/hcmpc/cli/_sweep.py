"""``hcmpc sweep``: a thin layer over :func:`hcmpc.sweep.sweep`.

``--out FILE.jsonl`` is the JSON-lines store itself (one row per line,
appended as rows finish). Any other ``--out FILE`` (``sweep.json``) is one
JSON document written atomically when the sweep ends or is interrupted
(``"partial": true``), and its rows stream to ``FILE.rows.jsonl`` meanwhile.
Rerunning the same command reuses the rows of that store.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from hcmpc.cli._fieldflags import add_flags, keywords
from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli._flags import load
from hcmpc.cli._help import add_command
from hcmpc.cli._output import Saved, dumps, save_json
from hcmpc.cli._simulate import check_run_outputs, invariance_of, parse_floats, warn
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, deferred_signals
from hcmpc.progress import EVERY_S
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.sweep import SweepProgress, SweepResult, plot_heatmaps, sweep, x0_grid
from hcmpc.sweep.api import sweep_run
from hcmpc.sweep.document import document, outputs
from hcmpc.sweep.options import SweepOptions
from hcmpc.sweep.spec import swept_family


def add_sweep_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``hcmpc sweep`` on the subparsers object ``sub`` (main adds the common flags)."""
    p = add_command(
        sub, "sweep", summary="simulate and certify a grid of (N, Ntilde); recommend a pair",
        description="Evaluate every (N, Ntilde) of a grid (and every initial state): the "
                    "certificates of 'hcmpc certify', with the same certify flags, and the closed "
                    "loop's cost and solve times; in this process by default, on local worker "
                    "processes (--workers) or on a Dask cluster (--scheduler). Recommends the pair "
                    "with the smallest Ntilde, then the cheapest, whose certified alpha meets "
                    "--target-alpha, with its bound J <= V(x0)/alpha.",
        examples=[("hcmpc sweep examples/mass_spring_damper.toml --N 6:8 --Ntilde 2:3 "
                   "--sigma auto --json"),
                  "hcmpc sweep scalar --N 5:12 --Ntilde 2:5 --target-alpha 0.9 --out sweep.json"])
    p.add_argument("config", help="a TOML file or the name of a built-in config")
    add_flags(p, "sweep", (SweepOptions,))
    states = p.add_mutually_exclusive_group()
    states.add_argument("--x0", action="append", default=None, metavar="a,b,...",
                        help="an initial state (repeat for several; default: the config's "
                             "[simulation] x0)")
    states.add_argument("--x0-grid", dest="x0_grid", type=int, default=None, metavar="K",
                        help="K states per coordinate over the bounding box of X1, those in X1 "
                             "(default: off)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="heat maps (PNG) of alpha, omega, mean and max solve time over "
                        "(N, Ntilde) (default: none)")
    add_flags(p, "sweep")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: {\"pairs\": [...], \"recommendation\": {...}}")
    p.set_defaults(func=cmd_sweep)
    return p


class SweepBar:
    """Progress on stderr: pairs done / total and the ETA.

    On a terminal a `rich <https://rich.readthedocs.io>`_ display (bar, pairs,
    rows, elapsed time and time remaining) that disappears at the end;
    otherwise one line when the sweep starts, one per tenth of the rows, and one
    at least every :data:`hcmpc.progress.EVERY_S` seconds (a watcher thread
    calls :meth:`tick`, so a row that computes for minutes is not silence).
    ``clock`` (default ``time.monotonic``) and ``watch=False`` let tests drive
    the lines without waiting.
    """

    def __init__(self, store: Path | None, stream: TextIO | None = None,
                 clock: Callable[[], float] | None = None, watch: bool = True) -> None:
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.store = store
        self.live: Any = None
        self.task: Any = None
        self.tenth = 0
        self.clock = clock or time.monotonic
        self.watch = watch
        self.last: SweepProgress | None = None
        self.last_line = self.started = self.clock()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, p: SweepProgress) -> None:
        self.last = p
        if p.stage == "start":
            self._start(p)
        elif p.stage == "row" and self.live is not None:
            self.live.update(self.task, completed=p.pairs_done,
                             description=f"{p.rows_done}/{p.rows_total} rows")
        elif p.stage == "row":
            tenth = math.floor(10 * p.rows_done / max(1, p.rows_total))
            due = self.clock() - self.last_line >= EVERY_S
            if tenth > self.tenth or p.rows_done == p.rows_total or due:
                self.tenth = max(tenth, self.tenth)
                self._line(self._status(p, p.elapsed_s, p.eta_s))

    def tick(self) -> None:
        """Off a terminal: a line when none was printed for :data:`EVERY_S` seconds."""
        p = self.last
        if self.live is not None or p is None or p.rows_done >= p.rows_total:
            return
        if self.clock() - self.last_line >= EVERY_S:
            self._line(self._status(p, self.clock() - self.started, None) + ", computing")

    @staticmethod
    def _status(p: SweepProgress, elapsed: float, eta: float | None) -> str:
        eta_text = "" if eta is None or p.rows_done == p.rows_total else f", ETA {_clock(eta)}"
        return (f"{p.pairs_done}/{p.pairs_total} pairs done ({p.rows_done}/{p.rows_total} "
                f"rows), {_clock(elapsed)} elapsed{eta_text}")

    def _start(self, p: SweepProgress) -> None:
        where = ("in this process" if p.executor == "serial" else
                 f"on {p.workers} worker processes" if p.executor == "process" else
                 "on the Dask cluster")
        reused = f"; {p.reused} of {p.rows_total} rows already in {self.store}" if p.reused \
            else ""
        todo = p.rows_total - p.rows_done
        self._line(f"{_count(todo, 'row')} to compute ({_count(p.pairs_total, 'pair')}) "
                   f"{where}{reused}")
        if self.tty and todo:
            self._live(p)
        elif todo and self.watch and self._thread is None:
            self._thread = threading.Thread(target=self._watch, name="hcmpc-sweep-progress",
                                            daemon=True)
            self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(1.0):
            self.tick()

    def _live(self, p: SweepProgress) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        console = Console(file=self.stream, stderr=self.stream is sys.stderr)
        self.live = Progress(TextColumn("sweep: pairs"), BarColumn(), MofNCompleteColumn(),
                             TextColumn("{task.description}"), TimeElapsedColumn(),
                             TextColumn("ETA"), TimeRemainingColumn(), console=console,
                             transient=True)
        self.live.start()
        self.task = self.live.add_task(f"{p.rows_done}/{p.rows_total} rows",
                                       total=p.pairs_total, completed=p.pairs_done)

    def _line(self, text: str) -> None:
        line = f"hcmpc: sweep: {text}"
        with self._lock:
            self.last_line = self.clock()
            if self.live is not None:
                self.live.console.print(line, markup=False, highlight=False, soft_wrap=True)
            else:
                try:
                    print(line, file=self.stream, flush=True)
                except (OSError, ValueError):
                    pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.live is not None:
            self.live.stop()
            self.live = None


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _clock(seconds: float) -> str:
    whole = round(max(0.0, seconds))
    hours, rest = divmod(whole, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


def _states(args: argparse.Namespace, cfg: Any) -> Any:
    if args.x0:
        return [parse_floats("--x0", text) for text in args.x0]
    if args.x0_grid is not None:
        return x0_grid(cfg.problem.X1, args.x0_grid, "--x0-grid")
    return None


def cmd_sweep(args: argparse.Namespace) -> int:
    overrides = flag_overrides(args, "sweep")
    cfg = load(args, overrides)
    swept_family(cfg.run)
    doc, store = outputs(args.out)
    store_flag = "--out" if doc is None else "--out (row store)"  # FILE.jsonl is the store
    check_run_outputs(cfg, {"--out": doc, store_flag: store, "--plot": args.plot})
    try:  # every flag checked before the X1 check's warning: an invalid flag is one error line
        ExecutionOptions.given(**keywords(args, "sweep", ExecutionOptions))
    except ConfigError as err:
        raise _renamed(err, args) from None
    invariance = invariance_of(cfg)
    x0s = _states(args, cfg)
    bar = SweepBar(store)
    stop: Interrupted | None = None
    run = None
    try:
        # the config is read and validated once, above: every row runs its RunSpec
        run = sweep_run(cfg, certify=not args.no_certify)
        result = sweep(run, N=args.N, Ntilde=args.Ntilde, x0s=x0s, out=store,
                       target_alpha=args.target_alpha, progress=bar,
                       **keywords(args, "sweep", ExecutionOptions))
    except ConfigError as err:
        raise _renamed(err, args) from None
    except Interrupted as err:
        if not isinstance(err.partial, SweepResult):
            raise
        stop, result = err, err.partial
    finally:
        bar.close()
    with deferred_signals(raise_after=stop is None):  # a second signal loses nothing
        return _finish(args, cfg, result, stop, invariance, doc, store, run)


def _finish(args: argparse.Namespace, cfg: Any, result: SweepResult, stop: Interrupted | None,
            invariance: Any, doc: Path | None, store: Path | None, run: Any = None) -> int:
    """Write the JSON document, print the table, report; the exit code.

    The CLI writes the document itself (:func:`hcmpc.sweep.document.document`, the same object
    the library writes for ``out="FILE.json"``) so that a document that cannot be written
    falls back to a file it names, after the table is printed.
    """
    full = document(result, backend=cfg.solver.backend, certified=not args.no_certify,
                    invariance=invariance.to_dict(), stop=stop, rows=doc is not None,
                    settings=(run or cfg.run).settings_dict())
    done = sum(r.status != "skipped" for r in result.rows)
    saved = Saved(Path(result.store) if result.store is not None else None)
    if doc is not None:
        saved = save_json(doc, full, "sweep")
    elif store is not None and result.store is None:
        saved = Saved(None, f"cannot write {str(store)!r}; the rows are printed only")
    printed = {key: value for key, value in full.items() if key != "rows"}
    print(dumps(printed) if args.json else _summary(result, not args.no_certify))
    if args.json and result.recommendation.warning:
        warn(result.recommendation.warning)
    where = saved.path
    if saved.note:
        print(f"hcmpc: {'error' if saved.failed else 'warning'}: {saved.note}", file=sys.stderr)
    if args.plot:
        _plot(result, args.plot)
    if stop is not None:
        print(f"hcmpc: interrupted by {stop.signal_name}: {done} completed rows"
              + (f" written to {where}" if where is not None else ""), file=sys.stderr)
        return stop.exit_code
    failed = [r for r in result.rows if r.status not in ("completed", "skipped")]
    if failed:
        first = failed[0]
        print(f"hcmpc: error: {len(failed)} of {len(result.rows)} closed loops did not complete "
              f"(first: N = {first.N}, Ntilde = {first.Ntilde}: "
              f"{' '.join(str(first.message).split())})", file=sys.stderr)
        return 1
    return int(saved.failed)


def _renamed(err: ConfigError, args: argparse.Namespace) -> ConfigError:
    """A library error under the flag the user typed."""
    flags = {f.name: f.flag for cls in (SweepOptions, ExecutionOptions) for f in cls.declared()
             if f.flag is not None}
    flags["x0s"] = ("--x0-grid" if args.x0_grid is not None else "--x0" if args.x0 else
                    "simulation.x0")
    head, _, rest = err.field.partition("[")
    if head in flags:
        return err.renamed(flags[head] + (f"[{rest}" if rest else ""))
    return err


def _plot(result: SweepResult, path: str) -> None:
    try:
        written = plot_heatmaps(result, path)
    except (OSError, HCMPCError) as err:
        warn(f"cannot write the heat maps to {path!r}: {err}")
        return
    print(f"hcmpc: sweep: heat maps written to {written}", file=sys.stderr)


def _summary(result: SweepResult, with_certificates: bool) -> str:
    """The readable table and the recommendation (:func:`hcmpc.sweep.display.summary`)."""
    from hcmpc.sweep.display import summary

    return summary(result, with_certificates, header=False)
