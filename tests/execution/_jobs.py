"""Module-level job functions for the runner tests (worker processes import them by name)."""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class Task:
    key: str


def threads(spec: object, task: Task) -> dict:
    """The BLAS/OpenMP threads the task ran with, and the process it ran in."""
    import numpy  # noqa: F401 - the BLAS of numpy is loaded
    from hcmpc.execution.runner import blas_threads

    return {"key": task.key, "pid": os.getpid(), "threads": blas_threads()}


def nothing(spec: object) -> None:
    return None


def die(spec: object) -> None:
    os._exit(3)  # a worker that cannot start


def error(spec: object, task: Task, message: str) -> dict:
    return {"key": task.key, "error": message}
