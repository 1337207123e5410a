"""Closed-loop data as it is computed, and the shifted warm start of the next solve.

:class:`Trajectory` keeps a closed loop in preallocated arrays (no per-step
objects) so that an interrupt never leaves half a step; :func:`shift` moves an
open-loop solution one step on for warm starts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hcmpc.solution import Solution


def shift(solution: Solution, step: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Solution:
    """Shift an open-loop solution by one step (repeat the last input) for warm starts.

    Multipliers, when the solution has them, move one stage on as well.
    """
    inputs = np.vstack([solution.inputs[1:], solution.inputs[-1:]])
    last = step(solution.states[-1], solution.inputs[-1])
    states = np.vstack([solution.states[1:], last[None, :]])
    return Solution(
        status=solution.status, value=solution.value, inputs=inputs, states=states,
        stage_costs=solution.stage_costs, solve_time=0.0, iterations=0,
        raw_status="shifted", problem=solution.problem, x0=states[0],
        active_set=solution.active_set,
        multipliers=None if solution.multipliers is None else solution.multipliers.shifted(),
    )


class Trajectory:
    """Closed-loop data in preallocated arrays that double when full (no per-step objects)."""

    def __init__(self, x0: np.ndarray, nu: int, steps: int) -> None:
        self.n = 0
        self.limit = steps
        self._alloc(min(steps, 1024), x0.size, nu)
        self.states[0] = x0

    def _alloc(self, cap: int, nx: int, nu: int) -> None:
        self.cap = cap
        self.states = np.empty((cap + 1, nx))
        self.inputs = np.empty((cap, nu))
        self.stage = np.empty(cap)
        self.values = np.empty(cap)
        self.times = np.empty(cap)
        self.walls = np.empty(cap)
        self.iters = np.empty(cap, dtype=int)
        self.viol = np.empty(cap)

    def _grow(self) -> None:
        old = (self.states, self.inputs, self.stage, self.values, self.times, self.walls,
               self.iters, self.viol)
        self._alloc(min(2 * self.cap, self.limit), self.states.shape[1], self.inputs.shape[1])
        new = (self.states, self.inputs, self.stage, self.values, self.times, self.walls,
               self.iters, self.viol)
        for a, b in zip(old, new):
            b[: a.shape[0]] = a

    def append(self, x_next: np.ndarray, u: np.ndarray, stage: float, value: float,
               time: float, iters: int, viol: float, wall: float = float("nan")) -> None:
        """Store one step; the count moves last, so an interrupt never leaves half a row.

        ``time`` is the solver's own solve time, ``wall`` the step's wall time (seconds).
        """
        if self.n == self.cap:
            self._grow()
        n = self.n
        self.states[n + 1] = x_next
        self.inputs[n] = u
        self.stage[n], self.values[n], self.times[n], self.walls[n] = stage, value, time, wall
        self.iters[n], self.viol[n] = iters, viol
        self.n = n + 1

    def arrays(self) -> dict[str, np.ndarray]:
        n = self.n
        return {"states": self.states[: n + 1].copy(), "inputs": self.inputs[:n].copy(),
                "stage_costs": self.stage[:n].copy(), "values": self.values[:n].copy(),
                "solve_times": self.times[:n].copy(), "step_times": self.walls[:n].copy(),
                "iterations": self.iters[:n].copy(),
                "constraint_violation": self.viol[:n].copy()}
