"""hcmpc.execution.runner: one loop in process, on a pool and on Dask; BLAS threads; start failures."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcmpc.exceptions import ConfigError, ExecutionError
from hcmpc.execution import runner
from hcmpc.execution.runner import Job, run
from hcmpc.settings import ExecutionOptions

from ._jobs import Task, die, error, nothing, threads

JOB = Job(threads, nothing, error, "test")
TASKS = [Task(f"t{i}") for i in range(4)]


def _collect(options: ExecutionOptions, job: Job = JOB) -> tuple[int, list[dict]]:
    out: list[dict] = []
    used = run(job, None, TASKS, out.append, options)
    return used, out


def test_serial_runs_here_with_one_blas_thread() -> None:
    import os

    used, rows = _collect(ExecutionOptions())
    assert used == 1 and [r["key"] for r in rows] == ["t0", "t1", "t2", "t3"]
    assert {r["pid"] for r in rows} == {os.getpid()}
    assert all(set(r["threads"].values()) <= {1} for r in rows)


def test_each_pool_worker_has_one_blas_thread() -> None:
    used, rows = _collect(ExecutionOptions(workers=2))
    assert used == 2 and sorted(r["key"] for r in rows) == ["t0", "t1", "t2", "t3"]
    assert all(r["threads"] and set(r["threads"].values()) == {1} for r in rows), rows


def test_a_pool_that_cannot_start_is_one_error_naming_the_fix() -> None:
    rows: list[dict] = []
    with pytest.raises(ExecutionError, match=r'if __name__ == "__main__":.*workers=1'):
        run(Job(threads, die, error, "test"), None, TASKS, rows.append,
            ExecutionOptions(workers=2))
    assert rows == []  # no per-task "worker died" rows


def test_workers_with_a_scheduler_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"^workers: "):
        ExecutionOptions(workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ConfigError, match=r"^workers: "):
        ExecutionOptions.given(workers=1, scheduler="tcp://127.0.0.1:1")
    assert ExecutionOptions.given(workers=None, scheduler="tcp://h:1").kind == "dask"


def test_dask_runs_through_the_client_executor() -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        used, rows = _collect(ExecutionOptions(scheduler=client))
    assert used == 1 and sorted(r["key"] for r in rows) == ["t0", "t1", "t2", "t3"]


#: the modules of hcmpc the engine may import (a low floor: no package cycle)
LOW = {"hcmpc.exceptions", "hcmpc._io", "hcmpc._json", "hcmpc._validate", "hcmpc.interrupts",
       "hcmpc.limits", "hcmpc.fields", "hcmpc.settings", "hcmpc.progress", "hcmpc.execution",
       "hcmpc.cache"}


def test_the_engine_imports_only_low_modules() -> None:
    """hcmpc.execution imports none of sweep, certificates, config, cli, controller (no cycle)."""
    import ast

    folder = Path(runner.__file__).parent
    seen = set()
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            seen.update(n for n in names if n.startswith("hcmpc"))
    assert seen and all(".".join(n.split(".")[:2]) in LOW for n in seen), seen
    # and the low modules import nothing of the engine's users either
    for name in LOW - {"hcmpc.execution"}:
        module = folder.parent / (name.split(".")[1] + ".py")
        package = folder.parent / name.split(".")[1] / "__init__.py"
        for path in [module] if module.exists() else list(package.parent.glob("*.py")):
            text = path.read_text()
            for high in ("hcmpc.sweep", "hcmpc.certificates", "hcmpc.config", "hcmpc.cli",
                         "hcmpc.controller"):
                assert f"from {high}" not in text and f"import {high}" not in text, (path, high)


@pytest.mark.parametrize("workers", [1, 2])
def test_rounds_asked_for_with_more_run_on_the_same_workers(workers: int) -> None:
    """``more`` is asked once every result is in; a pool sized for all the rounds is kept."""
    rounds = [[Task("r1a"), Task("r1b"), Task("r1c")], [Task("r2a")], []]
    seen: list[list[str]] = []
    out: list[dict] = []

    def more() -> list[Task]:
        seen.append(sorted(r["key"] for r in out))
        return rounds.pop(0)

    used = run(JOB, None, [Task("r0")], out.append, ExecutionOptions(workers=workers), more)
    assert used == workers
    assert seen == [["r0"], ["r0", "r1a", "r1b", "r1c"], ["r0", "r1a", "r1b", "r1c", "r2a"]]
    if workers > 1:  # one pool: the later rounds ran in the processes of the first
        assert len({r["pid"] for r in out}) <= workers
