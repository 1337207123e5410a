"""The stage-wise layout of an optimal control problem, shared by every transcription.

Stage ``k`` (``k = 0 .. N``) holds the state ``x_k`` and, for ``k < N``, the
input ``u_k``. Each constraint of the schedule on ``x_j`` (``j = 1 .. N``) is
split into

* **bounds**: box parts of the state constraints and a box input set, as
  lower/upper bounds on ``x_k`` and ``u_k``;
* **own rows** of stage ``j``: non-linking parts on ``x_j`` alone (keep-out
  balls, norm bounds, polytopes, general ``g(x) <= 0``);
* **linked rows** of stage ``j - 1``: linking parts ``g(x_{j-1}, x_j) <= 0``
  (CBF conditions), written as ``g(x_{j-1}, f(x_{j-1}, u_{j-1})) <= 0`` so
  that each stage's rows read only ``(x_k, u_k)``. On the dynamics this is the
  same set, so the optimum is unchanged;

and a polytopic input set gives input rows on every ``u_k``. Every row carries
the predicted state it constrains and a label (the schedule segment's, ``"U"``
or ``"dynamics"``), from which solver messages name the most violated
constraint (:meth:`StageLayout.worst_violation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.base import Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box


def flatten(constraint: Constraint | None) -> list[Constraint]:
    """The leaves of an :class:`~hcmpc.sets.nonlinear.Intersection` (or the constraint)."""
    if constraint is None:
        return []
    if isinstance(constraint, Intersection):
        return [leaf for part in constraint.parts for leaf in flatten(part)]
    return [constraint]


def _row_count(constraint: Constraint) -> int:
    """Rows of one constraint leaf (``g(x_prev, x) <= 0`` has ``len(g)`` rows)."""
    if constraint.is_affine:
        return constraint.affine_rows().count
    x = ca.SX.sym("x", constraint.dim)
    return int(constraint.expressions(x, x).numel())


@dataclass(frozen=True)
class Stage:
    """The constraint rows of stage ``k``: own rows on ``x_k``, linked rows of ``x_{k+1}``."""

    k: int
    own: tuple[Constraint, ...]
    linked: tuple[Constraint, ...]
    own_label: str
    linked_label: str

    def key(self, terminal: bool, polytope_inputs: bool) -> tuple:
        """Identity of the stage's row functions (stages with equal keys share kernels)."""
        return (terminal, polytope_inputs and not terminal,
                tuple(id(c) for c in self.own), tuple(id(c) for c in self.linked))


@dataclass(eq=False)
class StageLayout:
    """Bounds and row partition of one :class:`OptimalControlProblem` (module docstring).

    Attributes
    ----------
    lbx, ubx : ndarray, shape (N+1, nx)
        State bounds (``±inf`` where absent; row 0 is free: ``x_0`` is the initial state).
    lbu, ubu : ndarray, shape (N, nu)
        Input bounds (a box input set; ``±inf`` for a polytope, whose rows are path rows).
    stages : list of Stage
        ``N + 1`` stages.
    labels : list of str
        Segment label of each predicted state ``x_1 .. x_N``.
    polytope_inputs : bool
        The input set is a polytope (input rows on every stage ``k < N``).
    """

    problem: OptimalControlProblem
    lbx: np.ndarray = field(init=False)
    ubx: np.ndarray = field(init=False)
    lbu: np.ndarray = field(init=False)
    ubu: np.ndarray = field(init=False)
    stages: list[Stage] = field(init=False)
    labels: list[str] = field(init=False)
    polytope_inputs: bool = field(init=False)

    def __post_init__(self) -> None:
        p = self.problem
        N, nx, nu = p.N, p.nx, p.nu
        labels: list[str] = []
        for seg in p.schedule.segments:
            labels += [seg.label or "X"] * seg.length
        self.labels = labels
        self.lbx = np.full((N + 1, nx), -np.inf)
        self.ubx = np.full((N + 1, nx), np.inf)
        self.lbu = np.full((N, nu), -np.inf)
        self.ubu = np.full((N, nu), np.inf)
        self.polytope_inputs = not isinstance(p.inputs, Box)
        if isinstance(p.inputs, Box):
            self.lbu[:] = p.inputs.lower
            self.ubu[:] = p.inputs.upper
        own: list[list[Constraint]] = [[] for _ in range(N + 1)]
        linked: list[list[Constraint]] = [[] for _ in range(N + 1)]
        for j, constraint in enumerate(p.schedule.constraints(), start=1):
            for part in flatten(constraint):
                if isinstance(part, Box):
                    self.lbx[j] = np.maximum(self.lbx[j], part.lower)
                    self.ubx[j] = np.minimum(self.ubx[j], part.upper)
                elif part.links_previous:
                    linked[j - 1].append(part)
                else:
                    own[j].append(part)
        self.stages = [Stage(k, tuple(own[k]), tuple(linked[k]),
                             labels[k - 1] if k >= 1 else "", labels[k] if k < N else "")
                       for k in range(N + 1)]

    @property
    def N(self) -> int:
        return self.problem.N

    def size(self) -> tuple[int, int]:
        """``(variables, constraints)`` of the problem: a deterministic measure of its cost.

        Variables are ``u_0 .. u_{N-1}`` and ``x_1 .. x_N`` (``x_0`` is the given state);
        constraints count the finite state and input bounds, every row of the stage
        constraints (own and linked) and the rows of a polytopic input set on every
        ``u_k``. The dynamics equalities are not counted (they are the same ``N nx`` rows
        for every pair of one model).
        """
        p = self.problem
        bounds = int(np.isfinite(self.lbx[1:]).sum() + np.isfinite(self.ubx[1:]).sum()
                     + np.isfinite(self.lbu).sum() + np.isfinite(self.ubu).sum())
        rows = sum(_row_count(c) for st in self.stages for c in (*st.own, *st.linked))
        if self.polytope_inputs:
            rows += self.N * int(np.asarray(p.inputs.h).size)
        return p.N * (p.nx + p.nu), bounds + rows

    def stage_key(self, k: int) -> tuple:
        """Key of stage ``k``'s row functions (see :meth:`Stage.key`)."""
        return self.stages[k].key(k == self.N, self.polytope_inputs)

    def runs(self) -> list[tuple[int, int]]:
        """Maximal runs ``[k0, k1)`` of consecutive stages with equal keys."""
        out, start = [], 0
        for k in range(self.N + 1):
            if k == self.N or self.stage_key(k + 1) != self.stage_key(k):
                out.append((start, k + 1))
                start = k + 1
        return out
