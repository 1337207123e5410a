"""A piecewise-constant setpoint schedule: one closed loop that switches targets.

:func:`simulate_schedule` runs segment after segment: from each switch step the
problem is written about the new target (:func:`~hcmpc.tracking.track`, with
the input rate when one is given), its controller takes over from the state and
the last input the previous segment ended at, and its certificate is made again
(``certify``), since every segment is an HC-MPC problem of its own
(:mod:`hcmpc.tracking.coordinates` says why the paper's results hold in it).
A switch keeps the loop feasible when ``X1`` is control invariant: the state at
the switch lies in ``X1``, which is the same set in true coordinates for every
target. A failed solve stops the run cleanly; the segments so far are kept.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc.controller import HCMPC
from hcmpc.models.dynamics import Dynamics
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted
from hcmpc.problem import HCMPCProblem
from hcmpc.tracking.coordinates import track, with_input_rate
from hcmpc.tracking.loop import simulate_tracking
from hcmpc.trajectory import ClosedLoopResult

__all__ = ["ScheduleRun", "SegmentRun", "simulate_schedule"]


@dataclass(frozen=True, eq=False)
class SegmentRun:
    """One segment of a setpoint schedule.

    Attributes
    ----------
    start : int
        The closed-loop step the segment starts at.
    problem : HCMPCProblem
        The segment's problem, in its shifted coordinates (``problem.coordinates``).
    result : ClosedLoopResult
        Its closed loop in true coordinates (``J``: the cost of the deviations
        from this segment's target).
    report : object or None
        What ``certify`` returned for the segment (``None``: not asked for).
    """

    start: int
    problem: HCMPCProblem
    result: ClosedLoopResult
    report: Any = None

    @property
    def target(self) -> np.ndarray:
        assert self.problem.coordinates is not None
        return self.problem.coordinates.x_s


@dataclass(frozen=True, eq=False)
class ScheduleRun:
    """The closed loop of a setpoint schedule, segment by segment (true coordinates)."""

    segments: tuple[SegmentRun, ...] = field(default_factory=tuple)

    @property
    def success(self) -> bool:
        return bool(self.segments) and all(s.result.success for s in self.segments)

    @property
    def status(self) -> str:
        """The first segment status that is not ``"completed"``, else ``"completed"``."""
        return next((s.result.status for s in self.segments if not s.result.success),
                    "completed")

    @property
    def states(self) -> np.ndarray:
        """``x_0 .. x_K`` over every segment."""
        first = self.segments[0].result.states[:1]
        return np.vstack([first, *(s.result.states[1:] for s in self.segments)])

    @property
    def inputs(self) -> np.ndarray:
        return np.vstack([s.result.inputs for s in self.segments])

    def combined(self) -> ClosedLoopResult:
        """One :class:`ClosedLoopResult` of the whole run: every per-step array of the
        segments end to end (the states once at each switch), ``J`` their sum (each the cost
        of the deviations from its own target), convergence and any stop of the last segment,
        at run steps."""
        last, runs = self.segments[-1], [s.result for s in self.segments]
        res = last.result
        joined: dict[str, Any] = {}
        for f in dataclasses.fields(res):
            value = getattr(res, f.name)
            if not isinstance(value, np.ndarray) or value.ndim == 0 or value.size == 0:
                continue
            parts = [getattr(r, f.name) for r in runs]
            if len(value) == res.steps + 1:  # states: x_0 .. x_K
                joined[f.name] = np.concatenate([parts[0][:1], *(p[1:] for p in parts)])
            elif len(value) == res.steps:  # one entry per step
                joined[f.name] = np.concatenate(parts)
        counts: dict[str, int] = {}
        for r in runs:
            for key, n in r.raw_status_counts.items():
                counts[key] = counts.get(key, 0) + n
        return dataclasses.replace(
            res, **joined, closed_loop_cost=float(sum(r.closed_loop_cost for r in runs)),
            converged_step=None if res.converged_step is None else res.converged_step
            + last.start, failed_step=None if res.failed_step is None else res.failed_step
            + last.start, raw_status_counts=counts, solutions=[])


def _segments(targets: Sequence[tuple[int, Any, Any]], steps: int) -> list[tuple[int, int]]:
    """``(start, length)`` of every segment; switches must lie inside the run."""
    starts = [step for step, _, _ in targets]
    if starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])):
        raise ConfigError("target.switch", f"expected switch steps increasing from 0, got "
                                           f"{starts}")
    if starts[-1] >= steps:
        raise ConfigError("target.switch", f"the last switch (step {starts[-1]}) is not "
                                           f"before the end of the run ({steps} steps)")
    ends = [*starts[1:], steps]
    return [(a, b - a) for a, b in zip(starts, ends)]


def simulate_schedule(problem: HCMPCProblem, targets: Sequence[tuple[int, Any, Any]],
                      x0: Any, steps: int, *, u_prev: Any = None, S: Any = None,
                      certify: Callable[[HCMPC, np.ndarray], Any] | None = None,
                      controller: Callable[[HCMPCProblem], HCMPC] = HCMPC,
                      plant: Dynamics | None = None, **kwargs: Any) -> ScheduleRun:
    """Run a closed loop whose target switches at given steps.

    Parameters
    ----------
    problem : HCMPCProblem
        In the model's coordinates.
    targets : sequence of (step, x, u)
        From closed-loop step ``step`` on, regulate to ``x`` (steady input ``u``,
        ``None``: computed); the first at step 0.
    x0 : array_like
        The true initial state.
    steps : int
        Closed-loop steps in all.
    u_prev : array_like, optional
        The input before the first step (read with ``S``).
    S : array_like, optional
        Input-rate weights (:func:`~hcmpc.tracking.with_input_rate`).
    certify : callable, optional
        ``certify(controller, z0)`` for every segment, with the segment's
        controller and its start state in the segment's coordinates (e.g.
        ``lambda mpc, z: hcmpc.certify(mpc, x0=z)``); its value is the
        segment's ``report``.
    controller : callable
        Builds a segment's controller from its problem (default :class:`HCMPC`).
    plant : Dynamics, optional
        The simulated system, of the true state (written in each segment's coordinates:
        :meth:`~hcmpc.tracking.Coordinates.plant_in`); default: the model.
    **kwargs
        Keywords of :func:`~hcmpc.closed_loop.simulate` (``tol``, ``warm_start``,
        ``disturbance``, ``measurement``); every segment but the last runs all its steps.
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    p = None if u_prev is None else np.asarray(u_prev, dtype=float).reshape(-1)
    done: list[SegmentRun] = []
    last_stop = kwargs.pop("stop_at_convergence", None)
    spans = _segments(targets, steps)
    for i, ((start, length), (_, xs, us)) in enumerate(zip(spans, targets)):
        seg = track(problem, xs, us)
        seg = seg if S is None else with_input_rate(seg, S)
        mpc = controller(seg)
        assert seg.coordinates is not None
        if plant is not None:
            kwargs["plant"] = seg.coordinates.plant_in(plant)
        report = None if certify is None else certify(mpc, seg.coordinates.state_in(x, p))
        stop = last_stop if i == len(spans) - 1 else False
        try:
            res = simulate_tracking(mpc, x, length, u_prev=p, stop_at_convergence=stop,
                                    **kwargs)
        except Interrupted as err:  # the run so far, every segment end to end
            if isinstance(err.partial, ClosedLoopResult):
                err.partial = ScheduleRun((*done, SegmentRun(start, seg, err.partial,
                                                             report))).combined()
            raise
        done.append(SegmentRun(start, seg, res, report))
        if not res.success or res.steps == 0:
            break
        x, p = res.states[-1], res.inputs[-1]
    return ScheduleRun(tuple(done))
