"""Closed-loop simulation ``x_{k+1} = f(x_k, mu(x_k))`` (eq:closed-loop-dynamics).

The closed-loop cost eq:closed-loop-cost is summed until the state norm falls
below ``tol``; the result says whether that happened (``truncated``) and the
residual norm. The run stops there by default (``stop_at_convergence``). A
failed solve stops the run cleanly: everything computed so far is kept and
the result names the failing step and state; an interrupt raises
:class:`~hcmpc.interrupts.Interrupted` carrying the same partial result. The
trajectory is kept in preallocated arrays that grow by doubling, and the
number of steps is checked against :mod:`hcmpc.limits` first.

A result knows the model's sample time (``dt``, when the dynamics carry one)
and gives its time axis (:attr:`ClosedLoopResult.times`); it converts to a
pandas ``DataFrame`` with :meth:`ClosedLoopResult.to_dataframe` (pandas is an
optional dependency).
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted, interrupted
from hcmpc.limits import check_steps, steps_that_fit
from hcmpc.models.dynamics import Dynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.progress import progress_callback
from hcmpc.settings import SimulationSettings
from hcmpc.solution import Solution, Status
from hcmpc.trajectory import ClosedLoopResult, Trajectory, closed_loop_result, shift

__all__ = ["ClosedLoopResult", "simulate"]  # the result class lives with the trajectory

log = logging.getLogger(__name__)


def simulate(
    controller: HCMPC | MPC,
    x0: np.ndarray,
    steps: int,
    plant: Dynamics | Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    tol: float | None = None,
    keep_solutions: bool = False,
    warm_start: bool | None = None,
    *,
    stop_at_convergence: bool | None = None,
    progress: Callable[[int, int], None] | bool | None = None,
    output: bool = False,
) -> ClosedLoopResult:
    """Run the HC-MPC closed loop from ``x0`` for at most ``steps`` steps.

    ``tol``, ``warm_start`` and ``stop_at_convergence`` left at ``None`` take
    the defaults declared in :class:`~hcmpc.settings.SimulationSettings`.

    Parameters
    ----------
    controller : HCMPC or MPC
    x0 : array_like
    steps : int
        The most steps, checked against :mod:`hcmpc.limits` before anything is
        allocated (storing them must fit; with ``output`` see there).
    plant : Dynamics or callable, optional
        The simulated system (default: the controller's model).
    tol : float, optional
        ``J`` is summed until ``||x_k|| <= tol``.
    keep_solutions : bool
        Store every open-loop :class:`Solution` (a posteriori certificates
        read them).
    warm_start : bool, optional
        Start each solve from the shifted previous solution.
    stop_at_convergence : bool, optional
        Stop at the first step whose state satisfies ``||x_{k+1}|| <= tol``:
        ``J`` only sums stage costs before that state, so further steps change
        nothing but the run time. ``False`` runs all ``steps``.
    progress : callable or bool, optional
        ``progress(done, steps)`` after every step (the CLI draws a bar with it);
        ``True`` draws a progress bar on stderr (:mod:`hcmpc.progress`).
    output : bool
        Also written as JSON: refused if that cannot fit, or stops where it would not.

    Returns
    -------
    ClosedLoopResult
        With ``dt`` from the model (``problem.dynamics.dt``).

    Raises
    ------
    ConfigError
        ``steps`` or ``x0`` are invalid, or the run would exceed a limit.
    Interrupted
        SIGINT (or SIGTERM under :func:`~hcmpc.interrupts.signals_as_interrupts`)
        arrived; its ``partial`` attribute is the result so far, with
        ``status = "interrupted"``.
    """
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ConfigError("steps", f"expected an integer >= 1, got {steps!r}")
    if progress is not None and not callable(progress):  # progress=True: a bar (hcmpc.progress)
        with progress_callback(progress, "simulate", "steps") as bar:
            return simulate(controller, x0, steps, plant, tol, keep_solutions, warm_start,
                            stop_at_convergence=stop_at_convergence, progress=bar, output=output)
    given = {"tol": tol, "warm_start": warm_start, "stop_at_convergence": stop_at_convergence}
    run = SimulationSettings(steps=steps, **{k: v for k, v in given.items() if v is not None})
    x = np.asarray(x0, dtype=float).reshape(-1)
    problem = controller.problem
    if x.size != problem.nx:
        raise ConfigError("x0", f"expected {problem.nx} entries, got {x.size}")
    loop = _Loop(controller, run, _plant_step(plant, problem.dynamics), keep_solutions, progress)
    loop.memory_cap = _memory_cap(problem, run, keep_solutions, output)
    loop.run(x)
    result = closed_loop_result(loop.traj, problem.nu, run.tol, loop.status, loop.failed_step,
                     loop.failed_state, loop.message, loop.sols, loop.last_raw, dict(loop.raw),
                     getattr(problem.dynamics, "dt", None))
    if loop.stop is not None:
        loop.stop.partial = result
        raise loop.stop
    return result


def _memory_cap(problem: OptimalControlProblem, run: SimulationSettings, keep_solutions: bool,
                output: bool) -> tuple[int, str] | None:
    """Refuse a run whose storage (and, when every step runs, output) would not fit the memory
    limit; the most steps a run that may converge early can write (None: all of them)."""
    sizes = {"solutions_N": problem.N if keep_solutions else 0}
    check_steps(run.steps, problem.nx, problem.nu, **sizes, field="steps",
                output=output and not run.stop_at_convergence)
    if output and run.stop_at_convergence:
        return steps_that_fit(run.steps, problem.nx, problem.nu, **sizes, output=True)
    return None


def _plant_step(plant: Any, model: Dynamics) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The function that advances the simulated system (the model's own by default)."""
    if plant is None:
        return model.step
    return plant.step if isinstance(plant, Dynamics) else plant


class _Loop:
    """The state of one closed loop while it runs (what :func:`simulate` reports)."""

    def __init__(self, controller: HCMPC | MPC, run: SimulationSettings,
                 plant_step: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 keep_solutions: bool, progress: Callable[[int, int], None] | None) -> None:
        self.controller, self.settings, self.plant_step = controller, run, plant_step
        self.keep_solutions, self.progress = keep_solutions, progress
        self.traj: Trajectory
        self.sols: list[Solution] = []
        self.raw: Counter[str] = Counter()
        self.last_raw = ""
        self.status, self.message = "completed", ""
        self.failed_step: int | None = None
        self.failed_state: np.ndarray | None = None
        self.stop: Interrupted | None = None
        #: the most steps the memory limit holds and the sentence a run stopped there reports
        self.memory_cap: tuple[int, str] | None = None

    def _fail(self, status: str, k: int, x: np.ndarray, message: str) -> None:
        self.status, self.failed_step, self.failed_state = status, k, x.copy()
        self.message = message

    def run(self, x: np.ndarray) -> None:
        problem = self.controller.problem
        model_step, first, run = problem.dynamics.step, problem.first_constraint, self.settings
        self.traj = Trajectory(x, problem.nu, run.steps)
        previous: Solution | None = None
        try:
            for k in range(run.steps):
                if self.memory_cap is not None and k >= self.memory_cap[0]:
                    self._fail("memory_limit", k, x, self.memory_cap[1])
                    log.warning(self.message)
                    break
                start = time.perf_counter()  # the step: the warm-start shift and the solve
                guess = shift(previous, model_step) if previous is not None else None
                sol = self.controller.solve(x, warm_start=guess, check=False)
                wall = time.perf_counter() - start
                self.last_raw = sol.raw_status
                self.raw[self.last_raw] += 1
                if not sol.success:
                    text = f"step {k}: {sol.problem} {sol.status.value} at x = {x.tolist()}"
                    self._fail(sol.status.value, k, x, text + (f" ({sol.message})"
                                                               if sol.message else ""))
                    log.warning(self.message)
                    break
                u = sol.first_input
                x_next = np.asarray(self.plant_step(x, u), dtype=float).reshape(-1)
                if not np.all(np.isfinite(x_next)):
                    self._fail(Status.NUMERICAL_ERROR.value, k, x,
                               f"step {k}: the plant returned a non-finite state")
                    break
                viol = 0.0 if first is None else first.violation(x_next, x)
                self.traj.append(x_next, u, sol.stage_costs[0], sol.value, sol.solve_time,
                                 sol.iterations, viol, wall, sol.slack_max)
                if self.keep_solutions:
                    self.sols.append(sol)
                x = x_next
                if self.progress is not None:
                    self.progress(self.traj.n, run.steps)
                if run.stop_at_convergence and float(np.linalg.norm(x)) <= run.tol:
                    break
                previous = sol if run.warm_start else None
        except KeyboardInterrupt as err:
            self.stop = interrupted(err)
            self.status = "interrupted"
            self.message = f"interrupted by {self.stop.signal_name} after {self.traj.n} " \
                           "completed steps"
