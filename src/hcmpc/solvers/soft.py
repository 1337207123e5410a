"""The check of a soft problem's solution: slacks from the trajectory, the exact-penalty test.

A backend that supports soft sets (:attr:`~hcmpc.backends.Capabilities.soft_sets`)
returns the trajectory, its objective (stage costs plus the slack cost of
:mod:`hcmpc.sets.soft`) and the largest multiplier of a softened row.
:func:`soft_checked` then checks the trajectory against the problem *without*
the soft rows (dynamics, inputs and hard sets exactly as for a hard problem),
reads the slacks off the trajectory itself (``s = max(0, g(x_{j-1}, x_j))``,
not the solver's slack variables), checks the objective against the stage
costs plus their penalty, and decides :class:`~hcmpc.solution.PenaltyCheck`:
a positive slack on a hard problem that an LP finds feasible means the
penalty is below the dual norm, which is logged as a warning.
"""

from __future__ import annotations

import logging
import weakref
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hcmpc.backends import backends_with, declared
from hcmpc.exceptions import ConfigError
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.soft import DUAL_MARGIN, SLACK_TOL, slack_cost
from hcmpc.solution import PenaltyCheck, Solution, Status
from hcmpc.solvers.verify import findings, trajectory_check

if TYPE_CHECKING:
    from hcmpc.solvers.base import BuiltSolver

log = logging.getLogger(__name__)

_LPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def soft_labels(problem: OptimalControlProblem) -> list[str]:
    """The labels of the soft segments of ``problem`` (``["X1"]``), in schedule order."""
    return [seg.label or "segment" for seg in problem.schedule.segments if seg.soft]


def refuse_soft(name: str, problem: OptimalControlProblem) -> None:
    """Refuse a soft problem for a backend whose capabilities do not say ``soft_sets``."""
    if not problem.is_soft:
        return
    caps = declared(name)
    if caps is None or not caps.soft_sets:
        which = ", ".join(soft_labels(problem))
        able = ", ".join(backends_with(soft_sets=True))
        raise ConfigError("solver.backend", f"backend {name!r} does not support soft sets, "
                          f"and {which} of {problem.name} is soft ([sets.{which.split(',')[0]}] "
                          f"soft = true); use one of {able}, or make the set hard")


def slacks(problem: OptimalControlProblem, x0: np.ndarray,
           states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The slack of every softened row of the trajectory and its penalty (flat arrays).

    ``s = max(0, g(x_{j-1}, x_j))`` for the rows of each soft segment, ``j = 1 .. N``.
    """
    values: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    constraints = problem.schedule.constraints()
    for j, penalty in enumerate(problem.schedule.penalties(), start=1):
        constraint = constraints[j - 1]
        if penalty is None or constraint is None:
            continue
        prev = x0 if j == 1 else states[j - 1]
        res = np.maximum(constraint.residual(states[j], prev), 0.0)
        values.append(res)
        weights.append(np.full(res.size, penalty))
    if not values:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(values), np.concatenate(weights)


def _hard_feasible(problem: OptimalControlProblem, x0: np.ndarray) -> bool | None:
    """Whether the hard problem has a feasible point at ``x0`` (an LP; ``None``: not affine)."""
    hard = problem.hardened()
    if not (isinstance(hard.dynamics, LinearDynamics) and hard.schedule.is_affine):
        return None
    from hcmpc.transcription.stage_lp import StageLP

    lp = _LPS.get(problem)
    if lp is None:
        lp = _LPS[problem] = StageLP(hard)
    return lp.first_infeasible_stage(x0) is None


def penalty_check(problem: OptimalControlProblem, x0: np.ndarray, slack_max: float,
                  dual_max: float, penalty_min: float) -> PenaltyCheck:
    """What the slacks and the largest softened multiplier say (see :class:`PenaltyCheck`)."""
    scale = 1.0 + float(np.max(np.abs(x0), initial=0.0))
    if slack_max <= SLACK_TOL * scale:
        if dual_max < penalty_min * (1.0 - DUAL_MARGIN):
            return PenaltyCheck.EXACT
        return PenaltyCheck.TOO_SMALL
    feasible = _hard_feasible(problem, x0)
    if feasible is None:
        return PenaltyCheck.UNKNOWN
    return PenaltyCheck.TOO_SMALL if feasible else PenaltyCheck.RELAXED


def soft_checked(solver: BuiltSolver, x0: np.ndarray, sol: Solution,
                 dual_max: float) -> Solution:
    """``sol`` checked as a soft problem's solution, with its slacks and penalty check.

    ``sol.value`` is the backend's objective (stage costs plus slack cost); the
    accepted value is the cost of the returned trajectory plus the penalty of its
    slacks. A trajectory that fails the check of the problem without the soft rows
    is ``INACCURATE`` (with the numbers), as a hard one would be.
    """
    problem = solver.problem
    tol = solver.tolerances
    try:
        report = trajectory_check(problem.relaxed(), solver.compiled_check)(
            x0, sol.states, sol.inputs, min(tol.dynamics, tol.constraints))
    except ValueError as err:
        return solver.failed(x0, Status.SOLVER_ERROR, sol.raw_status, sol.solve_time,
                             sol.iterations, f"{solver.backend_name} returned {err}")
    s, weights = slacks(problem, x0, sol.states)
    penalised = slack_cost(weights, s)
    slack_max = float(np.max(s, initial=0.0))
    value = sol.value - penalised
    # the solver's slack variables equal these slacks to its primal tolerance: their cost is
    # known to that tolerance times the penalties, not to the value tolerance
    if abs(value - report.total) <= tol.constraints * float(np.sum(weights)) * (
            1.0 + float(np.max(np.abs(sol.states), initial=0.0))):
        value = report.total
    problems = findings(report, value, tol)
    if problems:
        return replace(sol, status=Status.INACCURATE, stage_costs=report.stage_costs,
                       slack_max=slack_max, soft_dual_max=dual_max,
                       message=f"{solver.backend_name} reported {sol.raw_status!r} but "
                               + "; ".join(problems))
    check = penalty_check(problem, x0, slack_max, dual_max,
                          float(np.min(weights, initial=np.inf)))
    message = sol.message
    if check is PenaltyCheck.TOO_SMALL:
        message = (f"soft sets {', '.join(soft_labels(problem))}: the penalty does not exceed "
                   f"the dual norm at x = {np.round(x0, 6).tolist()} (largest softened "
                   f"multiplier {dual_max:.6g}, largest slack {slack_max:.3g}) although the "
                   "hard problem is feasible; raise [sets.NAME] penalty")
        log.warning("%s: %s", problem.name, message)
    elif check is PenaltyCheck.RELAXED:
        message = (f"the hard problem is infeasible at x = {np.round(x0, 6).tolist()}: a "
                   f"constraint was relaxed (slack {slack_max:.3g})")
    elif check is PenaltyCheck.UNKNOWN:
        message = (f"a constraint was relaxed (slack {slack_max:.3g}) at x = "
                   f"{np.round(x0, 6).tolist()}; whether the hard problem is feasible there is "
                   "not decided (not linear with affine sets: no LP answers it)")
    return replace(sol, value=report.total + penalised, stage_costs=report.stage_costs,
                   slack_max=slack_max, soft_dual_max=dual_max, penalty_check=check,
                   message=message)
