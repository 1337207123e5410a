"""The work unit of a sweep: :class:`Task` (one row), keyed by the run's :attr:`~hcmpc.runspec.RunSpec.key`.

What every row shares, the problem family and every setting, is one
:class:`~hcmpc.runspec.RunSpec` (frozen and picklable; it travels to local
worker processes and to Dask workers). A task adds the pair and the initial
state; its key is derived from the run's key, so rows stored under another
run are never reused.
"""

from __future__ import annotations

from dataclasses import dataclass

from hcmpc.runspec import RunSpec, digest

#: the old name of what a worker receives (:mod:`hcmpc.sweep.runner`'s annotations)
SweepSpec = RunSpec


@dataclass(frozen=True, kw_only=True)
class Task:
    """One row to compute: a pair ``(N, Ntilde)`` at one initial state.

    Attributes
    ----------
    N, Ntilde : int
    x0 : tuple of float
    key : str
        Identity of the row: ``(N, Ntilde, x0, mode)`` and the run's key.
    """

    N: int
    Ntilde: int
    x0: tuple[float, ...]
    key: str

    @classmethod
    def of(cls, run: RunSpec, N: int, Ntilde: int, x0: tuple[float, ...]) -> Task:
        """The work unit of one row of ``run``."""
        key = digest([run.key, N, Ntilde, [repr(v) for v in x0], run.mode])[:24]
        return cls(N=N, Ntilde=Ntilde, x0=x0, key=key)
