"""Pointwise decomposition: the nodes of the ratios solved at one state.

The nodes are those of :mod:`hcmpc.certificates.formulas.ratios`.

For ``x_k`` the HC optimiser gives the stage costs ``lambda_n`` (eq:brkdwn),
the successor ``x_{k+1} = x_h^*(1|x_k)``, the switching state
``x_s = x_h^*(N-Ntilde+1|x_k)`` and, from the HC optimiser at ``x_{k+1}``,
``x_p = x_h^*(N-Ntilde|x_{k+1})``. The auxiliary problems at these states are
solved lazily, only when a ratio reads them, by the controller's cached
auxiliary solvers. A failed solve makes every ratio that needs it unavailable
(:class:`NodeFailed`); the reason is kept in :attr:`Decomposition.failures`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hcmpc.certificates.formulas.ratios import NodeSpec, Ratio, nodes
from hcmpc.controller import HCMPC
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import BuiltSolver


class NodeFailed(LookupError):
    """An auxiliary problem a ratio needs could not be solved at this state."""


def solver_for(mpc: HCMPC, key: tuple) -> BuiltSolver:
    """The controller's cached solver of problem ``key`` (``("hc", N, Nt)`` or ``("uc", M)``)."""
    if key[0] == "hc":
        return mpc.hc(key[1], key[2])
    return mpc.uc(key[1])


def _guess(states: np.ndarray, inputs: np.ndarray, horizon: int) -> Solution:
    """An initial guess of ``horizon`` steps from a (possibly shorter) trajectory piece.

    Pieces of the HC optimiser are optimal or nearly so for the auxiliary
    problems (Lemmas 2 and 6), which keeps NLP backends in the right basin
    around nonconvex constraints. Missing steps repeat the last input and
    hold the last state.
    """
    inputs = np.asarray(inputs)[:horizon]
    states = np.asarray(states)[: horizon + 1]
    if inputs.shape[0] < horizon:
        pad = horizon - inputs.shape[0]
        last_u = inputs[-1:] if inputs.shape[0] else np.zeros((1, inputs.shape[1]))
        inputs = np.vstack([inputs, np.repeat(last_u, pad, axis=0)])
        states = np.vstack([states, np.repeat(states[-1:], pad, axis=0)])
    return Solution(Status.OPTIMAL, 0.0, inputs, states, np.zeros(horizon), 0.0, 0, "guess",
                    "guess", states[0])


@dataclass
class Decomposition:
    """Lazily solved nodes at one state ``x``; implements the ratios' evaluation protocol.

    Parameters
    ----------
    mpc : HCMPC
        Supplies the (cached) solvers of every auxiliary problem.
    x : ndarray
        The state ``x_k``.
    known : dict, optional
        Solutions already available (``{"hc": ..., "hc_next": ...}`` from a closed loop).
    """

    mpc: HCMPC
    x: np.ndarray
    known: dict[str, Solution] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.x = np.asarray(self.x, dtype=float).reshape(-1)
        self.N, self.Ntilde = self.mpc.N, self.mpc.Ntilde
        self._spec: dict[str, NodeSpec] = nodes(self.N, self.Ntilde)
        self._solved: dict[str, Solution | None] = dict(self.known)

    # -- nodes ------------------------------------------------------------------------------
    def solution(self, node: str) -> Solution | None:
        """The node's optimal solution, or None if it (or a node it is solved at) failed."""
        if node in self._solved:
            return self._solved[node]
        key, parent, index = self._spec[node]
        if parent is None:
            at, piece = self.x, None
        else:
            parent_sol = self.solution(parent)
            if parent_sol is None:
                self._solved[node] = None
                return None
            at = parent_sol.states[index]
            piece = (parent_sol.states[index:], parent_sol.inputs[index:])
        solver = solver_for(self.mpc, key)
        guess = None
        if piece is not None and getattr(solver, "uses_initial_guess", False):
            guess = _guess(piece[0], piece[1], solver.problem.N)
        sol = solver.solve(at, warm_start=guess, check=False)
        if not sol.success and guess is not None:
            sol = solver.solve(at, check=False)
        if not sol.success:
            self.failures.append(f"{node}: {sol.problem} {sol.status.value} at "
                                 f"{np.round(at, 6).tolist()}" + (f" ({sol.message})"
                                                                   if sol.message else ""))
            self._solved[node] = None
            return None
        self._solved[node] = sol
        return sol

    def _need(self, node: str) -> Solution:
        sol = self.solution(node)
        if sol is None:
            raise NodeFailed(node)
        return sol

    # -- evaluation protocol ----------------------------------------------------------------
    def value(self, node: str) -> float:
        return float(self._need(node).value)

    def stage_cost(self, node: str, n: int) -> float:
        return float(self._need(node).stage_costs[n])

    def ratio(self, ratio: Ratio) -> tuple[float, float] | None:
        """``(numerator, denominator)`` of ``ratio`` here, or None where a needed node failed."""
        try:
            num, den = ratio(self)
        except NodeFailed:
            return None
        return float(num), float(den)

    # -- named quantities (a posteriori estimators and studies read them) --------------------
    @property
    def hc(self) -> Solution:
        return self._need("hc")

    @property
    def hc_next(self) -> Solution | None:
        return self.solution("hc_next")

    @property
    def tail_s(self) -> Solution | None:
        return self.solution("tail_s")

    @property
    def short_s(self) -> Solution | None:
        return self.solution("short_s")

    @property
    def uc_s(self) -> Solution | None:
        return self.solution("uc_s")

    @property
    def tail_p(self) -> Solution | None:
        return self.solution("tail_p")

    @property
    def short_p(self) -> Solution | None:
        return self.solution("short_p")

    @property
    def uc_p(self) -> Solution | None:
        return self.solution("uc_p")

    @property
    def lambdas(self) -> np.ndarray:
        """``lambda_n = l(x_h^*(n|x_k), u_h^*(n|x_k))``, ``n = 0..N-1``."""
        return self.hc.stage_costs

    @property
    def lambda0(self) -> float:
        return float(self.hc.stage_costs[0])

    @property
    def value_hc(self) -> float:
        """``V_N^Ntilde(x_k)``."""
        return float(self.hc.value)

    @property
    def x_next(self) -> np.ndarray:
        return self.hc.states[1]

    @property
    def x_s(self) -> np.ndarray:
        """Switching state ``x_h^*(N-Ntilde+1|x_k)``."""
        return self.hc.states[self.N - self.Ntilde + 1]

    @property
    def x_p(self) -> np.ndarray | None:
        """``x_h^*(N-Ntilde|x_{k+1})``."""
        nxt = self.hc_next
        return None if nxt is None else nxt.states[self.N - self.Ntilde]

    def tail_values(self) -> np.ndarray | None:
        """``V_{Nt-n}(x_d^*(n|x_s))`` for ``n = 0..Nt-1`` (``n = 0``: ``V_Nt(x_s)``), or None."""
        names = ["uc_s"] + [f"c2[{n}]" for n in range(1, self.Ntilde)]
        sols = [self.solution(name) for name in names]
        if any(s is None for s in sols):
            return None
        return np.array([s.value for s in sols if s is not None])


def decompose(mpc: HCMPC, x: np.ndarray, hc: Solution | None = None,
              hc_next: Solution | None = None) -> Decomposition:
    """A :class:`Decomposition` at ``x`` (the HC problem is solved there unless ``hc`` is given).

    Raises the controller's :class:`~hcmpc.exceptions.InfeasibleError` or
    :class:`~hcmpc.exceptions.SolverError` when eq:VN_Ntilde itself fails at ``x``.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    known = {"hc": hc if hc is not None else mpc.solve(x)}
    if hc_next is not None:
        known["hc_next"] = hc_next
    return Decomposition(mpc, x, known)
