"""Closed loop of a K-segment ``[[schedule]]`` problem.

:func:`hcmpc.closed_loop.simulate` reads ``controller.problem`` (``nx``,
``nu``, ``dynamics``, ``X1``) and ``controller.solve``; :class:`ScheduleController`
provides them for an :class:`~hcmpc.problem.OptimalControlProblem` whose
schedule has any number of segments, applying the first optimal input.
The constraint checked on closed-loop states is the first segment's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.models.dynamics import Dynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets import Box, Constraint
from hcmpc.solution import Solution
from hcmpc.solvers import build_solver, default_backend


@dataclass(frozen=True, eq=False)
class _ScheduleView:
    ocp: OptimalControlProblem
    X1: Constraint

    @property
    def nx(self) -> int:
        return self.ocp.nx

    @property
    def nu(self) -> int:
        return self.ocp.nu

    @property
    def dynamics(self) -> Dynamics:
        return self.ocp.dynamics

    @property
    def N(self) -> int:
        return self.ocp.N


class ScheduleController:
    """Receding-horizon controller of one :class:`OptimalControlProblem` (built once)."""

    def __init__(self, ocp: OptimalControlProblem, backend: str | None = None,
                 options: dict[str, Any] | None = None) -> None:
        self.ocp = ocp
        self.backend = backend or default_backend(ocp)
        self.solver = build_solver(ocp, self.backend, **(options or {}))
        first = ocp.schedule.segments[0].constraint
        unconstrained = Box(np.full(ocp.nx, -np.inf), np.full(ocp.nx, np.inf), name="domain")
        self.problem = _ScheduleView(ocp, first if first is not None else unconstrained)

    def solve(self, x: np.ndarray, warm_start: Solution | None = None, check: bool = True) -> Solution:
        return self.solver.solve(x, warm_start=warm_start, check=check)
