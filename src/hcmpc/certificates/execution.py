"""Where the global method's work units run, and the checkpoint that lets a run resume.

The executors are the sweep's (:mod:`hcmpc.sweep.runner`): in-process, a local
process pool of ``workers`` processes, or an existing Dask cluster
(``scheduler``); they hand every finished :class:`~hcmpc.certificates.units.UnitResult`
to the calling process, which appends it to the checkpoint file. The merge does
not depend on the executor (:mod:`~hcmpc.certificates.units`), so neither do
the certificates.

A SIGINT/SIGTERM (:class:`~hcmpc.interrupts.Interrupted`) stops the units:
those finished are kept (and already in the checkpoint), the interrupt is
returned to the caller, which reports the bounds reached so far.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc._validate import as_int, describe
from hcmpc.certificates.bounds.units import (
    DONE,
    Unit,
    UnitContext,
    UnitResult,
    prepare,
    run_unit,
    unit_error,
)
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted, clear_pending, interrupted

#: first line of a checkpoint file
FORMAT = "hcmpc-certify-checkpoint/1"


@dataclass(frozen=True, kw_only=True)
class Execution:
    """How the units of one certification run (none of it changes the certificates).

    Attributes
    ----------
    workers : int >= 1
        Local worker processes (1: in this process).
    scheduler : str or dask.distributed.Client, optional
        ``tcp://host:port`` or a scheduler file of a Dask cluster, or a connected
        ``Client``; the units then run there.
    checkpoint : str or Path, optional
        File every finished unit is appended to.
    resume : bool
        Start from the units already in ``checkpoint`` (a file written for other
        data is refused).
    """

    workers: int = 1
    scheduler: Any = None
    checkpoint: str | Path | None = None
    resume: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "workers", as_int("workers", self.workers, 1))
        sched = self.scheduler
        if sched is not None and not hasattr(sched, "submit"):
            if not isinstance(sched, (str, Path)) or not str(sched).strip():
                raise ConfigError("scheduler", "expected an address such as tcp://host:8786 or "
                                               f"a scheduler file, got {describe(sched)}")
            object.__setattr__(self, "scheduler", str(sched))
        if self.checkpoint is not None:
            if not isinstance(self.checkpoint, (str, Path)):
                raise ConfigError("checkpoint", f"expected a file name, got "
                                                f"{describe(self.checkpoint)}")
            object.__setattr__(self, "checkpoint", Path(self.checkpoint))
        if not isinstance(self.resume, bool):
            raise ConfigError("resume", f"expected True or False, got {describe(self.resume)}")
        if self.resume and self.checkpoint is None:
            raise ConfigError("resume", "resuming needs the checkpoint file (--checkpoint FILE)")

    @property
    def kind(self) -> str:
        """``"dask"``, ``"process"`` or ``"serial"``."""
        if self.scheduler is not None:
            return "dask"
        return "process" if self.workers > 1 else "serial"


class Checkpoint:
    """A JSON-lines file: a header naming the data, then one finished unit per line."""

    def __init__(self, path: Path, key: str, n_units: int) -> None:
        self.path, self.key, self.n_units = path, key, n_units

    def load(self) -> dict[str, UnitResult]:
        """The finished units of a checkpoint of the same data (none if the file is absent)."""
        if not self.path.exists():
            return {}
        lines = self.path.read_text().splitlines()
        try:
            head = json.loads(lines[0]) if lines else {}
            if head.get("format") != FORMAT or head.get("key") != self.key:
                raise ConfigError("resume", f"{self.path} is the checkpoint of another "
                                            "certification (other problem data or options)")
            out = {}
            for line in lines[1:]:
                try:
                    result = UnitResult.from_json(json.loads(line))
                except json.JSONDecodeError:
                    continue  # a line cut short when the run was stopped
                out[result.key] = result
            return out
        except (ValueError, KeyError, TypeError, IndexError) as err:
            raise ConfigError("resume", f"{self.path} is not a certification checkpoint: "
                                        f"{err}") from err

    def start(self, kept: dict[str, UnitResult]) -> None:
        """Write the header and the units kept from an earlier run (a fresh file otherwise)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w") as fh:
            fh.write(json.dumps({"format": FORMAT, "key": self.key, "units": self.n_units}) + "\n")
            for result in kept.values():
                fh.write(json.dumps(result.to_json()) + "\n")

    def append(self, result: UnitResult) -> None:
        with self.path.open("a") as fh:
            fh.write(json.dumps(result.to_json()) + "\n")


def execute(ctx: UnitContext, units: Sequence[Unit], execution: Execution,
            on_result: Callable[[UnitResult, dict[str, UnitResult]], None] | None = None
            ) -> tuple[dict[str, UnitResult], Interrupted | None]:
    """Run the units not yet done; returns every result by key and the interrupt, if any."""
    store = None
    results: dict[str, UnitResult] = {}
    if execution.checkpoint is not None:
        store = Checkpoint(Path(execution.checkpoint), ctx.key, len(units))
        if execution.resume:
            results = {k: r for k, r in store.load().items() if r.status == DONE}
        store.start(results)
    todo = [u for u in units if u.key not in results]

    def on_row(result: UnitResult) -> None:
        results[result.key] = result
        if store is not None and result.status == DONE:
            store.append(result)
        if on_result is not None:
            on_result(result, results)

    from hcmpc.sweep import runner  # the sweep's executors (imported here: the sweep imports us)

    job = runner.Job(run_unit, prepare, unit_error, "hcmpc-certify")
    try:
        if not todo:
            pass
        elif execution.kind == "serial":
            runner.run_serial(ctx, todo, on_row, job=job)
        elif execution.kind == "process":
            runner.run_process_pool(ctx, todo, execution.workers, on_row, job=job)
        else:
            sched = execution.scheduler
            client = sched if hasattr(sched, "submit") else None
            runner.run_dask(ctx, todo, on_row, client=client,
                            scheduler=None if client is not None else sched, job=job)
    except KeyboardInterrupt as err:
        clear_pending()  # handled here: the solves of the report must not raise it again
        return results, interrupted(err)
    return results, None
