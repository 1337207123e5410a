"""Closed-loop simulation ``x_{k+1} = f(x_k, mu(x_k))`` (eq:closed-loop-dynamics).

The closed-loop cost eq:closed-loop-cost is summed until the state norm falls
below ``tol``; the result says whether that happened (``truncated``) and the
residual norm. A failed solve stops the run cleanly: everything computed so
far is kept and the result names the failing step and state.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.models.dynamics import Dynamics
from hcmpc.solution import Solution, Status

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClosedLoopResult:
    """Closed-loop trajectory and its bookkeeping.

    Attributes
    ----------
    status : str
        ``"completed"`` or the :class:`~hcmpc.solution.Status` value of the
        failed solve (``"infeasible"``, ``"solver_error"``, ...).
    states : ndarray, shape (K+1, nx)
    inputs, stage_costs, values, solve_times, iterations : ndarrays over the K steps
        ``values[k] = V_N^Ntilde(x_k)``.
    closed_loop_cost : float
        ``J`` summed until ``||x_k|| <= tol``.
    converged_step : int or None
        First ``k`` with ``||x_k|| <= tol``.
    truncated : bool
        True when the tolerance was never reached (``J`` is a partial sum).
    residual_norm : float
        ``||x_K||`` at the last state.
    constraint_violation : ndarray, shape (K,)
        Violation of the near-term set (``X1``, or the first segment of a
        schedule) by each closed-loop state ``x_1 .. x_K`` (CBF terms read
        ``x_{k-1}``).
    failed_step, failed_state, message
        Where and why the run stopped early (``None`` if it did not).
    solutions : list of Solution
        Open-loop solutions at each step (when ``keep_solutions``).
    """

    status: str
    states: np.ndarray
    inputs: np.ndarray
    stage_costs: np.ndarray
    values: np.ndarray
    solve_times: np.ndarray
    iterations: np.ndarray
    closed_loop_cost: float
    converged_step: int | None
    truncated: bool
    residual_norm: float
    tol: float
    constraint_violation: np.ndarray
    failed_step: int | None = None
    failed_state: np.ndarray | None = None
    message: str = ""
    solutions: list[Solution] = field(default_factory=list, repr=False)

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def steps(self) -> int:
        return int(self.inputs.shape[0])

    @property
    def constraint_violation_max(self) -> float:
        return float(np.max(self.constraint_violation)) if self.constraint_violation.size else 0.0

    @property
    def value_initial(self) -> float:
        return float(self.values[0]) if self.values.size else float("nan")

    def solve_time_stats(self, skip_first: bool = False) -> dict[str, float]:
        """Mean, median and max solve time in milliseconds."""
        times = self.solve_times[1:] if skip_first and self.solve_times.size > 1 else self.solve_times
        if times.size == 0:
            return {"mean": 0.0, "median": 0.0, "max": 0.0}
        ms = 1e3 * times
        return {"mean": float(np.mean(ms)), "median": float(np.median(ms)), "max": float(np.max(ms))}


def shift(solution: Solution, step: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Solution:
    """Shift an open-loop solution by one step (repeat the last input) for warm starts."""
    inputs = np.vstack([solution.inputs[1:], solution.inputs[-1:]])
    last = step(solution.states[-1], solution.inputs[-1])
    states = np.vstack([solution.states[1:], last[None, :]])
    return Solution(
        status=solution.status, value=solution.value, inputs=inputs, states=states,
        stage_costs=solution.stage_costs, solve_time=0.0, iterations=0,
        raw_status="shifted", problem=solution.problem, x0=states[0],
        active_set=solution.active_set,
    )


def simulate(
    controller: HCMPC | MPC,
    x0: np.ndarray,
    steps: int,
    plant: Dynamics | Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    tol: float = 1e-6,
    keep_solutions: bool = False,
    warm_start: bool = True,
) -> ClosedLoopResult:
    """Run the HC-MPC closed loop from ``x0`` for ``steps`` steps.

    Parameters
    ----------
    controller : HCMPC or MPC
    x0 : array_like
    steps : int
    plant : Dynamics or callable, optional
        The simulated system (default: the controller's model).
    tol : float
        ``J`` is summed until ``||x_k|| <= tol``.
    keep_solutions : bool
        Store every open-loop :class:`Solution` (a posteriori certificates
        read them).
    warm_start : bool
        Start each solve from the shifted previous solution.
    """
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ConfigError("simulation.steps", f"expected an integer >= 1, got {steps!r}")
    x = np.asarray(x0, dtype=float).reshape(-1)
    problem = controller.problem
    if x.size != problem.nx:
        raise ConfigError("simulation.x0", f"expected {problem.nx} entries, got {x.size}")
    model_step = problem.dynamics.step
    plant_step: Callable[[np.ndarray, np.ndarray], np.ndarray]
    if plant is None:
        plant_step = model_step
    elif isinstance(plant, Dynamics):
        plant_step = plant.step
    else:
        plant_step = plant
    first = problem.first_constraint
    states, inputs, stage, values, times, iters, viol, sols = [x], [], [], [], [], [], [], []
    status, failed_step, failed_state, message = "completed", None, None, ""
    guess: Solution | None = None
    for k in range(steps):
        sol = controller.solve(x, warm_start=guess, check=False)
        if not sol.success:
            status, failed_step, failed_state = sol.status.value, k, x.copy()
            message = f"step {k}: {sol.problem} {sol.status.value} at x = {x.tolist()}"
            if sol.message:
                message += f" ({sol.message})"
            log.warning(message)
            break
        u = sol.first_input
        x_next = np.asarray(plant_step(x, u), dtype=float).reshape(-1)
        if not np.all(np.isfinite(x_next)):
            status, failed_step, failed_state = Status.NUMERICAL_ERROR.value, k, x.copy()
            message = f"step {k}: the plant returned a non-finite state"
            break
        inputs.append(u)
        stage.append(sol.stage_costs[0])
        values.append(sol.value)
        times.append(sol.solve_time)
        iters.append(sol.iterations)
        viol.append(0.0 if first is None else first.violation(x_next, x))
        if keep_solutions:
            sols.append(sol)
        states.append(x_next)
        x = x_next
        guess = shift(sol, model_step) if warm_start else None
    states_arr = np.asarray(states)
    norms = np.linalg.norm(states_arr, axis=1)
    below = np.nonzero(norms <= tol)[0]
    converged = int(below[0]) if below.size else None
    stage_arr = np.asarray(stage, dtype=float)
    J = float(np.sum(stage_arr[:converged])) if converged is not None else float(np.sum(stage_arr))
    return ClosedLoopResult(
        status=status,
        states=states_arr,
        inputs=np.asarray(inputs, dtype=float).reshape(-1, problem.nu),
        stage_costs=stage_arr,
        values=np.asarray(values, dtype=float),
        solve_times=np.asarray(times, dtype=float),
        iterations=np.asarray(iters, dtype=int),
        closed_loop_cost=J,
        converged_step=converged,
        truncated=converged is None,
        residual_norm=float(norms[-1]),
        tol=tol,
        constraint_violation=np.asarray(viol, dtype=float),
        failed_step=failed_step,
        failed_state=failed_state,
        message=message,
        solutions=sols,
    )
