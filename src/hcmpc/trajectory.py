"""Closed-loop data as it is computed, its result, and the shifted warm start of the next solve.

:class:`Trajectory` keeps a closed loop in preallocated arrays (no per-step
objects) so that an interrupt never leaves half a step; :func:`shift` moves an
open-loop solution one step on for warm starts; :class:`ClosedLoopResult` is
what a finished (or stopped) loop reports (:func:`hcmpc.closed_loop.simulate`
runs the loop; ``hcmpc.closed_loop.ClosedLoopResult`` is the same class).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc._display import Displayed, closed_loop_rows, closed_loop_summary
from hcmpc.exceptions import HCMPCError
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
    """Closed-loop data in preallocated arrays that double when full (no per-step objects).

    Per state ``x_0 .. x_K``: ``states`` (true) and ``measured`` (what the controller
    read); per step ``k < K``: the input, costs, times, the disturbance ``w_k`` and the
    violations of the true ``x_{k+1}`` in ``X1`` and ``X2`` and of ``u_k`` in ``U``.
    """

    #: per-state arrays (cap + 1 rows of nx), per-step arrays of nx, of nu, and scalars
    _STATES = ("states", "measured")
    _SCALARS = ("stage", "values", "times", "walls", "iters", "viol", "viol_X2", "viol_U",
                "slack")

    def __init__(self, x0: np.ndarray, nu: int, steps: int,
                 y0: np.ndarray | None = None) -> None:
        self.n = 0
        self.limit = steps
        self._alloc(min(steps, 1024), x0.size, nu)
        self.states[0] = x0
        self.measured[0] = x0 if y0 is None else y0

    def _alloc(self, cap: int, nx: int, nu: int) -> None:
        self.cap = cap
        for name in self._STATES:
            setattr(self, name, np.empty((cap + 1, nx)))
        self.inputs = np.empty((cap, nu))
        self.dist = np.empty((cap, nx))
        for name in self._SCALARS:
            setattr(self, name, np.empty(cap, dtype=int if name == "iters" else float))

    def _names(self) -> tuple[str, ...]:
        return (*self._STATES, "inputs", "dist", *self._SCALARS)

    def _grow(self) -> None:
        old = [getattr(self, name) for name in self._names()]
        self._alloc(min(2 * self.cap, self.limit), self.states.shape[1], self.inputs.shape[1])
        for a, name in zip(old, self._names()):
            getattr(self, name)[: a.shape[0]] = a

    def append(self, x_next: np.ndarray, u: np.ndarray, stage: float, value: float,
               time: float, iters: int, viol: float, wall: float = float("nan"), *,
               y_next: np.ndarray | None = None, w: np.ndarray | None = None,
               viol_X2: float = 0.0, viol_U: float = 0.0, slack: float = 0.0) -> None:
        """Store one step; the count moves last, so an interrupt never leaves half a row.

        ``time`` is the solver's own solve time, ``wall`` the step's wall time (seconds);
        ``y_next`` the measurement of ``x_next`` (default: exact), ``w`` the disturbance
        that moved the plant to it (default: none), ``slack`` the solve's largest slack of a
        soft set (:mod:`hcmpc.sets.soft`).
        """
        if self.n == self.cap:
            self._grow()
        n = self.n
        self.states[n + 1] = x_next
        self.measured[n + 1] = x_next if y_next is None else y_next
        self.inputs[n] = u
        self.dist[n] = 0.0 if w is None else w
        self.stage[n], self.values[n], self.times[n], self.walls[n] = stage, value, time, wall
        self.iters[n], self.viol[n], self.viol_X2[n], self.viol_U[n] = iters, viol, viol_X2, \
            viol_U
        self.slack[n] = slack
        self.n = n + 1

    def arrays(self) -> dict[str, np.ndarray]:
        n = self.n
        return {"states": self.states[: n + 1].copy(), "inputs": self.inputs[:n].copy(),
                "measured_states": self.measured[: n + 1].copy(),
                "disturbances": self.dist[:n].copy(),
                "stage_costs": self.stage[:n].copy(), "values": self.values[:n].copy(),
                "solve_times": self.times[:n].copy(), "step_times": self.walls[:n].copy(),
                "iterations": self.iters[:n].copy(),
                "constraint_violation": self.viol[:n].copy(), "slacks": self.slack[:n].copy(),
                "violation_X2": self.viol_X2[:n].copy(), "violation_U": self.viol_U[:n].copy()}


@dataclass(frozen=True)
class ClosedLoopResult(Displayed):
    """Closed-loop trajectory and its bookkeeping.

    Attributes
    ----------
    status : str
        ``"completed"``, ``"interrupted"`` (a signal stopped the run; the
        data is what was completed), ``"memory_limit"`` (the memory limit
        holds no more steps, :func:`~hcmpc.closed_loop.simulate`) or the
        :class:`~hcmpc.solution.Status` value of the failed solve (``"infeasible"``, ``"solver_error"``, ...).
    states : ndarray, shape (K+1, nx)
        The true states ``x_0 .. x_K`` of the simulated plant.
    inputs, stage_costs, values, solve_times, iterations : ndarrays over the K steps
        ``values[k] = V_N^Ntilde(y_k)``, the model's value at the state the controller
        read; ``stage_costs[k] = l(x_k, u_k)`` at the true state; ``solve_times``
        (seconds) are the solver's own
        (:attr:`Solution.solve_time <hcmpc.solution.Solution.solve_time>`: the backend's
        inner solve, without setting up the problem for ``x_k`` or building the result).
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
        schedule) by each true closed-loop state ``x_1 .. x_K`` (CBF terms read
        ``x_{k-1}``): entry ``k`` is the amount by which the largest constraint
        row of ``X1`` at ``x_{k+1}`` exceeds its bound (0 inside);
        :attr:`violation_X1` is the same array.
    failed_step, failed_state, message
        Where and why the run stopped early (``None`` if it did not);
        ``failed_state`` is the state the failed solve was given (the measured one).
    solutions : list of Solution
        Open-loop solutions at each step (when ``keep_solutions``).
    raw_status : str
        The backend's own status of the last solve (the failing one, if any).
    raw_status_counts : dict
        How often each raw status occurred over the run.
    dt : float or None
        Sample time of the model in seconds (``None``: not known; time axes
        then count steps).
    step_times : ndarray over the K steps
        Wall time of each whole controller step in seconds: the warm-start shift
        plus the ``solve`` call (the problem set up for ``x_k``, the solve, the
        :class:`~hcmpc.solution.Solution`), measured with ``time.perf_counter``;
        what a real-time loop must fit in its sample time (the plant's simulation
        is not included).
    slacks : ndarray over the K steps
        The largest slack of a soft set in each step's solve (0 where nothing was relaxed or
        no set is soft; :attr:`Solution.slack_max <hcmpc.solution.Solution.slack_max>`).
    measured_states : ndarray, shape (K+1, nx)
        ``y_k = x_k + v_k``, the states the controller read (``states`` when the
        measurement is exact).
    disturbances : ndarray, shape (K, nx)
        ``w_k`` of ``x_{k+1} = f_p(x_k, u_k) + w_k`` (zeros without ``[disturbance]``).
    violation_X2 : ndarray, shape (K,)
        As ``constraint_violation``, for the tail set (``X2``, or the last segment
        of a schedule; zeros where it is the domain).
    violation_U : ndarray, shape (K,)
        Violation of ``U`` by each applied input ``u_0 .. u_{K-1}``.
    conditions : str
        How the simulated loop differs from the model's (``"nominal"``: the
        model itself, no disturbance, exact measurement).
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
    raw_status: str = ""
    raw_status_counts: dict[str, int] = field(default_factory=dict)
    dt: float | None = None
    step_times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    slacks: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    measured_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    disturbances: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    violation_X2: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    violation_U: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    conditions: str = "nominal"

    @property
    def slack_max(self) -> float:
        """The largest slack of a soft set over the run (0: no constraint was relaxed)."""
        return float(np.max(self.slacks)) if self.slacks.size else 0.0

    @property
    def violation_X1(self) -> np.ndarray:
        """Violation of ``X1`` by the true ``x_1 .. x_K`` (:attr:`constraint_violation`)."""
        return self.constraint_violation

    @property
    def nominal(self) -> bool:
        """Whether the loop simulated the model itself, undisturbed and measured exactly."""
        return self.conditions == "nominal"

    def violation_max(self) -> dict[str, float]:
        """The largest violation of ``X1``, ``X2`` and ``U`` over the run (0 when none)."""
        return {name: float(np.max(v)) if v.size else 0.0 for name, v in
                (("X1", self.constraint_violation), ("X2", self.violation_X2),
                 ("U", self.violation_U))}

    def summary(self) -> str:
        """The readable multi-line summary (``print(result)``): status, ``J``, times."""
        return closed_loop_summary(self)

    def _table(self) -> tuple[str, list[str], list[list[str]]]:
        return "closed loop", ["quantity", "value"], closed_loop_rows(self)

    @property
    def times(self) -> np.ndarray:
        """Time of each state ``x_0 .. x_K``: ``k * dt`` seconds, or ``k`` when ``dt`` is unknown."""
        steps = np.arange(self.states.shape[0], dtype=float)
        return steps * self.dt if self.dt is not None else steps

    @property
    def time_unit(self) -> str:
        """``"s"`` when the sample time is known, else ``"step"``."""
        return "s" if self.dt is not None else "step"

    def to_dataframe(self) -> Any:
        """The trajectory as a pandas ``DataFrame``, one row per state ``x_0 .. x_K``.

        Columns: ``step``, ``time`` (seconds, or steps when ``dt`` is unknown),
        ``x[i]`` for each state, ``u[j]`` for each input, ``stage_cost``,
        ``value`` (``V(x_k)``), ``solve_time_ms`` (the solver's own), ``step_time_ms``
        (the whole step's wall time), ``iterations`` and
        ``constraint_violation`` (of ``x_k``). The last row (the final state)
        has no input: its input columns are NaN, and so are the first row's
        ``constraint_violation``.

        Raises
        ------
        HCMPCError
            pandas is not installed (``pip install pandas``).
        """
        try:
            import pandas as pd
        except ModuleNotFoundError as err:
            raise HCMPCError('to_dataframe needs pandas, which is not installed: pip install '
                             'pandas (or pip install "hcmpc[interop]")') from err
        K = self.steps
        pad = lambda v: np.concatenate([np.asarray(v, dtype=float), [np.nan]])
        data: dict[str, Any] = {"step": np.arange(K + 1), "time": self.times}
        for i in range(self.states.shape[1]):
            data[f"x[{i}]"] = self.states[:, i]
        for j in range(self.inputs.shape[1]):
            data[f"u[{j}]"] = pad(self.inputs[:, j])
        data["stage_cost"] = pad(self.stage_costs)
        data["value"] = pad(self.values)
        data["solve_time_ms"] = pad(1e3 * self.solve_times)
        data["step_time_ms"] = pad(1e3 * self.step_times) if self.step_times.size == K \
            else np.full(K + 1, np.nan)
        data["iterations"] = pad(self.iterations)
        data["constraint_violation"] = np.concatenate([[np.nan], self.constraint_violation])
        return pd.DataFrame(data)

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def partial(self) -> bool:
        """Whether a signal stopped the run before it finished."""
        return self.status == "interrupted"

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
        """Mean, median and max of the solver's own solve time in milliseconds."""
        return _stats(self.solve_times, skip_first)

    def step_time_stats(self, skip_first: bool = False) -> dict[str, float]:
        """Mean, median and max wall time of a whole step (``step_times``) in milliseconds.

        Size a real-time loop with these (its ``max``), not with the solver's own time.
        """
        return _stats(self.step_times, skip_first)


def _stats(seconds: np.ndarray, skip_first: bool) -> dict[str, float]:
    times = seconds[1:] if skip_first and seconds.size > 1 else seconds
    times = times[np.isfinite(times)]
    if times.size == 0:
        return {"mean": 0.0, "median": 0.0, "max": 0.0}
    ms = 1e3 * times
    return {"mean": float(np.mean(ms)), "median": float(np.median(ms)), "max": float(np.max(ms))}


def closed_loop_result(traj: Trajectory, nu: int, tol: float, status: str, failed_step: int | None,
            failed_state: np.ndarray | None, message: str, sols: list[Solution],
            raw_status: str, raw_counts: dict[str, int],
            dt: float | None = None, conditions: str = "nominal") -> ClosedLoopResult:
    """The result of a closed loop from its :class:`Trajectory` (``J`` summed until ``tol``)."""
    data = traj.arrays()
    states = data["states"]
    norms = np.linalg.norm(states, axis=1)
    below = np.nonzero(norms <= tol)[0]
    converged = int(below[0]) if below.size else None
    stage_arr = data["stage_costs"]
    J = float(np.sum(stage_arr[:converged])) if converged is not None else float(np.sum(stage_arr))
    return ClosedLoopResult(
        status=status,
        states=states,
        inputs=data["inputs"].reshape(-1, nu),
        stage_costs=stage_arr,
        values=data["values"],
        solve_times=data["solve_times"],
        step_times=data["step_times"],
        slacks=data["slacks"],
        iterations=data["iterations"],
        closed_loop_cost=J,
        converged_step=converged,
        truncated=converged is None,
        residual_norm=float(norms[-1]),
        tol=tol,
        constraint_violation=data["constraint_violation"],
        failed_step=failed_step,
        failed_state=failed_state,
        message=message,
        solutions=sols,
        raw_status=raw_status,
        raw_status_counts=raw_counts,
        dt=dt,
        measured_states=data["measured_states"],
        disturbances=data["disturbances"],
        violation_X2=data["violation_X2"],
        violation_U=data["violation_U"],
        conditions=conditions,
    )
