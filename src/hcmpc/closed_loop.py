"""Closed-loop simulation ``x_{k+1} = f(x_k, mu(x_k))`` (eq:closed-loop-dynamics).

The loop may simulate a plant that is not the model, with an additive process
disturbance and measurement noise (:mod:`hcmpc.plant`): ``x_{k+1} = f_p(x_k,
u_k) + w_k``, ``u_k = mu(x_k + v_k)``; the result then keeps the true and the
measured states, the disturbances and the violations of ``X1``, ``X2`` and ``U``
by the true states and inputs. Such a loop is not the nominal one the paper's
results are about: ``J`` is the realised cost of the true states, ``values`` the
model's ``V`` at the measured ones (``result.conditions`` says how the loop differs).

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
from hcmpc.plant import PlantSetup, Streams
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
    disturbance: Any = None,
    measurement: Any = None,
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
        The simulated system ``f_p`` (default: the controller's model); a model
        must have the model's ``nx`` and ``nu``.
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
    disturbance, measurement : DisturbanceSettings, MeasurementSettings or mapping, optional
        Process disturbance ``w_k`` and noise ``v_k`` on the state the controller reads
        (:mod:`hcmpc.settings.plant`; a mapping of the fields: ``{"std": [...], "seed": 1}``).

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
                            disturbance=disturbance, measurement=measurement,
                            stop_at_convergence=stop_at_convergence, progress=bar, output=output)
    given = {"tol": tol, "warm_start": warm_start, "stop_at_convergence": stop_at_convergence}
    run = SimulationSettings(steps=steps, **{k: v for k, v in given.items() if v is not None})
    x = np.asarray(x0, dtype=float).reshape(-1)
    problem = controller.problem
    if x.size != problem.nx:
        raise ConfigError("x0", f"expected {problem.nx} entries, got {x.size}")
    setup = PlantSetup.of(problem.dynamics, plant, disturbance, measurement)
    return _run(controller, x, run, setup, keep_solutions, progress, output)


def _run(controller: HCMPC | MPC, x: np.ndarray, run: SimulationSettings, setup: PlantSetup,
         keep_solutions: bool, progress: Callable[[int, int], None] | None,
         output: bool) -> ClosedLoopResult:
    """The loop of :func:`simulate` on ``setup`` from ``x`` (arguments checked); its result."""
    problem = controller.problem
    loop = _Loop(controller, run, setup.streams(), keep_solutions, progress)
    loop.conditions = setup.describe()
    loop.memory_cap = _memory_cap(problem, run, keep_solutions, output)
    loop.run(x)
    result = closed_loop_result(loop.traj, problem.nu, run.tol, loop.status, loop.failed_step,
                     loop.failed_state, loop.message, loop.sols, loop.last_raw, dict(loop.raw),
                     getattr(problem.dynamics, "dt", None), setup.describe())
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


def _tail(problem: Any) -> Any:
    """The tail set: ``X2`` of an HC-MPC problem, the last segment's of a schedule (or None)."""
    if hasattr(problem, "X2"):
        return problem.X2
    segments = problem.schedule.segments
    return segments[-1].constraint if len(segments) > 1 else None


class _Loop:
    """The state of one closed loop while it runs (what :func:`simulate` reports)."""

    def __init__(self, controller: HCMPC | MPC, run: SimulationSettings,
                 streams: Streams, keep_solutions: bool,
                 progress: Callable[[int, int], None] | None) -> None:
        self.controller, self.settings, self.streams = controller, run, streams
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
        #: how the simulated loop differs from the model's (:meth:`PlantSetup.describe`)
        self.conditions = "nominal"

    def _fail(self, status: str, k: int, x: np.ndarray, message: str) -> None:
        self.status, self.failed_step, self.failed_state = status, k, x.copy()
        self.message = message

    def run(self, x: np.ndarray) -> None:
        problem, run, streams = self.controller.problem, self.settings, self.streams
        y = streams.measure(x)
        self.traj = Trajectory(x, problem.nu, run.steps, y)
        previous: Solution | None = None
        try:
            for k in range(run.steps):
                if self.memory_cap is not None and k >= self.memory_cap[0]:
                    self._fail("memory_limit", k, y, self.memory_cap[1])
                    log.warning(self.message)
                    break
                sol = self._step(k, x, y, previous)
                if sol is None:
                    break
                x, y = self.traj.states[self.traj.n], self.traj.measured[self.traj.n]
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

    def _step(self, k: int, x: np.ndarray, y: np.ndarray,
              previous: Solution | None) -> Solution | None:
        """Solve at the measured ``y``, move the plant on from the true ``x`` and store the
        step; ``None`` when the run stops here (the reason recorded)."""
        problem = self.controller.problem
        start = time.perf_counter()  # the step: the warm-start shift and the solve
        guess = shift(previous, problem.dynamics.step) if previous is not None else None
        sol = self.controller.solve(y, warm_start=guess, check=False)
        wall = time.perf_counter() - start
        self.last_raw = sol.raw_status
        self.raw[self.last_raw] += 1
        noisy = self.streams.noise is not None
        where = f"the measured state y = {y.tolist()} (true x = {x.tolist()})" if noisy \
            else f"x = {x.tolist()}"
        if not sol.success:
            text = f"step {k}: {sol.problem} {sol.status.value} at {where}" + (
                f" ({sol.message})" if sol.message else "")
            if self.conditions != "nominal" and k > 0:
                text += f"; the loop is not the model's ({self.conditions})"
            self._fail(sol.status.value, k, y, text)
            log.warning(self.message)
            return None
        u = sol.first_input
        x_next, w = self.streams.advance(x, u)
        if not np.all(np.isfinite(x_next)):
            self._fail(Status.NUMERICAL_ERROR.value, k, y,
                       f"step {k}: the plant returned a non-finite state")
            return None
        first, tail = problem.first_constraint, _tail(problem)
        stage = float(problem.cost(x, u)) if noisy else sol.stage_costs[0]
        self.traj.append(x_next, u, stage, sol.value, sol.solve_time, sol.iterations,
                         0.0 if first is None else first.violation(x_next, x), wall,
                         y_next=self.streams.measure(x_next), w=w,
                         viol_X2=0.0 if tail is None else tail.violation(x_next, x),
                         viol_U=problem.inputs.violation(u), slack=sol.slack_max)
        if self.keep_solutions:
            self.sols.append(sol)
        return sol
