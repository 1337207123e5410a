"""The work unit of a sweep: :class:`Task` (one row), keyed by the run's :attr:`~hcmpc.runspec.RunSpec.key`.

What every row shares, the problem family and every setting, is one
:class:`~hcmpc.runspec.RunSpec` (frozen and picklable; it travels to local
worker processes and to Dask workers). A task adds the pair and the initial
state; its key is derived from the run's key, so rows stored under another
run are never reused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.runspec import RunSpec, digest


def swept_family(run: RunSpec) -> HCMPCProblem:
    """The HC-MPC family a sweep varies ``(N, Ntilde)`` of; a schedule config is refused, and
    so is a closed loop that is not the model's (a sweep's rows are nominal loops)."""
    problem = run.hc_problem
    if problem is None:
        raise ConfigError("schedule", "sweep varies (N, Ntilde); this config uses a K-segment "
                                      "[[schedule]]")
    realised = [name for name in ("plant", "disturbance", "measurement")
                if name in (run.config_data or {})]
    if run.disturbance.distribution is not None and "disturbance" not in realised:
        realised.append("disturbance")
    if run.measurement.std is not None and "measurement" not in realised:
        realised.append("measurement")
    if realised:
        raise ConfigError(realised[0], "a sweep compares horizons on the nominal closed loop "
                                       "(plant = model, no disturbance, exact measurement); "
                                       f"remove [{'], ['.join(realised)}] to sweep, or run "
                                       "hcmpc simulate for the realised loop")
    return problem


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

    def head(self, run: RunSpec) -> dict[str, Any]:
        """The first fields of this task's row (what identifies it), key first."""
        return {"key": self.key, "spec": run.key, "N": self.N, "Ntilde": self.Ntilde,
                "x0": list(self.x0), "mode": run.mode}
