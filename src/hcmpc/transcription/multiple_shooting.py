"""Multiple-shooting transcription of an :class:`OptimalControlProblem` for CasADi NLP solvers.

Decision vector, stage-interleaved (the layout structure-exploiting solvers
such as fatrop detect): ``w = [u_0, x_1, u_1, x_2, .., u_{N-1}, x_N]`` with
the initial state ``x_0`` as a parameter. Constraints per stage, in order:
the dynamics gap ``f(x_j, u_j) - x_{j+1} = 0``, the input rows of ``U`` (for
a polytope) and the state constraint of ``x_{j+1}`` as ``g <= 0``. The state
constraint of a soft segment is ``g <= s`` with slacks ``s >= 0`` appended to
``w`` after ``x_N`` and the penalty of :mod:`hcmpc.sets.soft` added to the cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.polyhedral import Box
from hcmpc.sets.soft import SLACK_CURVATURE


@dataclass(frozen=True)
class Transcription:
    nlp: dict
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    equality: np.ndarray  # bool per constraint: dynamics rows
    stage_of_row: np.ndarray  # predicted-state index per constraint row
    label_of_row: tuple[str, ...]
    u_index: np.ndarray  # (N, nu) indices into w
    x_index: np.ndarray  # (N, nx) indices of x_1..x_N into w
    objective_scale: float
    soft_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # rows of g

    def pack(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        w = np.zeros(self.lbw.size)
        w[self.u_index] = inputs
        w[self.x_index] = states[1:]
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return w[self.x_index], w[self.u_index]


class _Rows:
    """The constraint rows of the NLP as they are appended, with their bounds and labels."""

    def __init__(self) -> None:
        self.parts: list[Any] = []
        self.lbg: list[float] = []
        self.ubg: list[float] = []
        self.eq: list[bool] = []
        self.stage: list[int] = []
        self.label: list[str] = []

    def add(self, expr: Any, rows: int, stage: int, label: str, equality: bool) -> None:
        self.parts.append(expr)
        self.lbg += [0.0 if equality else -np.inf] * rows
        self.ubg += [0.0] * rows
        self.eq += [equality] * rows
        self.stage += [stage] * rows
        self.label += [label] * rows


def transcribe(problem: OptimalControlProblem, objective_scale: float = 1.0) -> Transcription:
    """Build the NLP dictionary ``{x, p, f, g}`` and its bounds."""
    N, nx, nu = problem.N, problem.nx, problem.nu
    f = problem.dynamics.casadi_function()
    l = problem.cost.casadi_function()
    x0 = ca.MX.sym("x0", nx)
    w_parts: list[Any] = []
    g = _Rows()
    lbw: list[float] = []
    ubw: list[float] = []
    u_index = np.zeros((N, nu), dtype=int)
    x_index = np.zeros((N, nx), dtype=int)
    offset = 0
    labels = _stage_labels(problem)
    constraints = problem.schedule.constraints()
    inputs = problem.inputs
    x_prev = x0
    J: Any = 0  # becomes an MX expression
    penalties = problem.schedule.penalties()
    slack_parts: list[Any] = []
    soft_rows: list[int] = []
    for j in range(N):
        u = ca.MX.sym(f"u{j}", nu)
        x_next = ca.MX.sym(f"x{j + 1}", nx)
        w_parts += [u, x_next]
        u_index[j] = np.arange(offset, offset + nu)
        x_index[j] = np.arange(offset + nu, offset + nu + nx)
        offset += nu + nx
        boxed = isinstance(inputs, Box)
        lbw += list(inputs.lower) if boxed else [-np.inf] * nu
        ubw += list(inputs.upper) if boxed else [np.inf] * nu
        lbw += [-np.inf] * nx
        ubw += [np.inf] * nx
        J = J + l(x_prev, u)
        g.add(f(x_prev, u) - x_next, nx, j + 1, "dynamics", equality=True)
        if not boxed:
            g.add(ca.mtimes(ca.DM(inputs.H), u) - ca.DM(inputs.h), inputs.H.shape[0], j, "U",
                  equality=False)
        constraint = constraints[j]
        if constraint is not None:
            expr = constraint.expressions(x_prev, x_next)
            rows = expr.shape[0]
            if penalties[j] is not None:  # soft: g <= s, s >= 0, penalised
                slack = ca.MX.sym(f"s{j + 1}", rows)
                slack_parts.append(slack)
                soft_rows += list(range(len(g.lbg), len(g.lbg) + rows))
                expr = expr - slack
                J = J + penalties[j] * ca.sum1(slack + 0.5 * SLACK_CURVATURE * slack**2)
            g.add(expr, rows, j + 1, labels[j], equality=False)
        x_prev = x_next
    n_slack = sum(part.shape[0] for part in slack_parts)
    w_parts += slack_parts
    lbw += [0.0] * n_slack
    ubw += [np.inf] * n_slack
    nlp = {"x": ca.vertcat(*w_parts), "p": x0, "f": J / objective_scale,
           "g": ca.vertcat(*g.parts)}
    return Transcription(
        nlp=nlp,
        lbw=np.array(lbw),
        ubw=np.array(ubw),
        lbg=np.array(g.lbg),
        ubg=np.array(g.ubg),
        equality=np.array(g.eq, dtype=bool),
        stage_of_row=np.array(g.stage, dtype=int),
        label_of_row=tuple(g.label),
        u_index=u_index,
        x_index=x_index,
        objective_scale=objective_scale,
        soft_rows=np.array(soft_rows, dtype=int),
    )


def initial_guess(problem: OptimalControlProblem, x0: np.ndarray, warm_start) -> tuple[
    np.ndarray, np.ndarray
]:
    """States ``(N+1, nx)`` and inputs ``(N, nu)`` to start from.

    A warm start of the same horizon is used as is (the closed loop shifts it);
    otherwise the state is held at ``x0`` with zero input.
    """
    N = problem.N
    if warm_start is not None and warm_start.success and warm_start.inputs.shape[0] == N:
        return warm_start.states, warm_start.inputs
    return np.tile(x0, (N + 1, 1)), np.zeros((N, problem.nu))


def worst_violation(tr: Transcription, g: np.ndarray) -> tuple[int, str, float]:
    """(stage, label, amount) of the most violated constraint row at ``g``."""
    viol = np.maximum(g - tr.ubg, tr.lbg - g)
    viol = np.where(np.isfinite(viol), viol, 0.0)
    i = int(np.argmax(viol))
    return int(tr.stage_of_row[i]), tr.label_of_row[i], float(viol[i])


#: a set violated by less than this at the dynamics' own state is not named as binding
BINDING_TOL = 1e-6


def infeasibility_detail(problem: OptimalControlProblem, tr: Transcription, g: np.ndarray,
                         w: np.ndarray, x0: np.ndarray) -> str:
    """Why a failed solve's point is infeasible, for the failure message.

    The largest violated row at the solver's point (:func:`worst_violation`). When
    that is a dynamics gap, an interior-point solver gave way in the dynamics to
    keep the state rows: the state the dynamics themselves reach from the previous
    predicted state with the solver's input is then checked against that stage's
    set, and a set it violates is named as what makes ``x0`` infeasible (with the
    inputs at their bounds when they are), instead of "a dynamics violation".
    """
    stage, label, amount = worst_violation(tr, g)
    text = f"largest violation {amount:.3g} of {label} at x_{stage}"
    if label != "dynamics" or not 1 <= stage <= problem.N:
        return text
    states, inputs = tr.unpack(w)
    prev = np.asarray(x0, float) if stage == 1 else states[stage - 2]
    u = inputs[stage - 1]
    reached = np.asarray(problem.dynamics.step(prev, u), float).reshape(-1)
    constraint = problem.schedule.constraints()[stage - 1]
    viol = 0.0 if constraint is None else float(constraint.violation(reached, prev))
    if not np.isfinite(viol) or viol <= BINDING_TOL:
        return text
    name = _stage_labels(problem)[stage - 1]
    lo, hi = tr.lbw[tr.u_index[stage - 1]], tr.ubw[tr.u_index[stage - 1]]
    saturated = bool(np.all(np.isclose(u, lo) | np.isclose(u, hi)))
    held = f" with u_{stage - 1} = {np.round(u, 6).tolist()} at its bounds" if saturated else ""
    return (f"the dynamics from x_{stage - 1} reach x_{stage} = {np.round(reached, 4).tolist()}"
            f"{held}, outside {name} by {viol:.3g}: {name} at x_{stage} is likely what makes "
            f"x0 infeasible (the solver's point trades it for a dynamics gap of {amount:.3g})")


def _stage_labels(problem: OptimalControlProblem) -> list[str]:
    """The set's label of each predicted state ``x_1 .. x_N`` (as :func:`transcribe`)."""
    labels: list[str] = []
    for seg in problem.schedule.segments:
        labels += [seg.label or "X"] * seg.length
    return labels
