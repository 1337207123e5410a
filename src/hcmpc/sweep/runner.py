"""The sweep's job for the execution engine (:mod:`hcmpc.execution.runner`).

Each row is one task: :func:`hcmpc.sweep._worker.evaluate` on one
:class:`~hcmpc.sweep.spec.Task`, run where :class:`~hcmpc.settings.ExecutionOptions`
says (in this process, a local process pool or a Dask cluster); a task that
produced no row (its worker died, the Dask task was lost) is :func:`error_row`.
"""

from __future__ import annotations

from typing import Any

from hcmpc.execution.runner import Job
from hcmpc.runspec import RunSpec
from hcmpc.sweep._worker import evaluate, initialize
from hcmpc.sweep.result import ERROR
from hcmpc.sweep.spec import Task


def error_row(spec: RunSpec, task: Task, message: str) -> dict[str, Any]:
    """The row of a task that produced no result."""
    return {**task.head(spec), "status": ERROR, "message": message}


#: the sweep's rows
SWEEP_JOB = Job(evaluate, initialize, error_row, "hcmpc-sweep")
