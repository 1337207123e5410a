"""The coordinates a problem is written in, and the problems of a setpoint and an input rate.

:func:`track` writes an :class:`~hcmpc.problem.HCMPCProblem` in shifted
coordinates about a checked steady state (:func:`~hcmpc.tracking.steady_state`);
:func:`with_input_rate` augments it with the previous input. The problem they
return carries its :class:`Coordinates`, which map true states and inputs in
and out (:meth:`Coordinates.state_in`, :meth:`Coordinates.true_result`) and
say, in every certificate report, which coordinates a certificate is in
(:meth:`Coordinates.to_dict`).

Why the paper's results carry over. The shifted problem is an HC-MPC problem
eq:VN_Ntilde of its own, for the system eq:system ``x~+ = f~(x~, u~)`` with
``f~(x~, u~) = f(x~ + x_s, u~ + u_s) - x_s``: ``f~(0, 0) = 0`` because
``(x_s, u_s)`` is an equilibrium, ``U - u_s`` is compact and contains 0
because ``u_s`` is in ``U``, and ``0`` lies in ``X1 - x_s``, inside ``X2 -
x_s`` (Section II, sec:formulation). The stage cost ``l(x~, u~)`` is the same
function, now of the deviations, so Assumption pdc holds as before, and a
translation maps a control-invariant set onto a control-invariant set of the
shifted system (for ``x`` in ``X1`` and ``u`` with ``f(x, u)`` in ``X1``,
``f~(x - x_s, u - u_s) = f(x, u) - x_s`` is in ``X1 - x_s``), so Assumption
wellpd holds for the shifted problem exactly when it holds for the original
one, and so do Assumptions ass2 and ass4 (their value functions are the same
numbers at corresponding states). Lemma lem:cl-ub-optimality, Theorems thm1
and thm2 and Propositions prop_lb, corol1 and corol2 therefore apply
verbatim: the certificates bound the closed-loop cost eq:closed-loop-cost of
the deviations ``x - x_s``, ``u - u_s``. With an input-rate weight the state is
``z = (x~, u_prev - u_s)`` with ``z+ = (f~(x~, u~), u~)``; the cost ``l(x~, u~)
+ (u~ - p~)' S (u~ - p~)`` vanishes only at ``z = 0, u~ = 0`` (Assumption pdc
jointly in ``(z, u~)``), and the sets ``X1 x (U - u_s)``, ``X2 x (U - u_s)``
hold every reachable ``z``: the certificates are those of this augmented
system.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.tracking.shift import (augmented_cost, augmented_dynamics, augmented_set,
                                  shifted_dynamics, shifted_set)
from hcmpc.tracking.steady import SteadyState, steady_state

if TYPE_CHECKING:
    from hcmpc.models.dynamics import Dynamics
    from hcmpc.problem import HCMPCProblem
    from hcmpc.solution import Solution
    from hcmpc.trajectory import ClosedLoopResult

__all__ = ["Coordinates", "coordinates_dict", "coordinates_of", "track", "with_input_rate"]

#: what a report says of a problem in the model's own coordinates
MODEL = "model coordinates (x, u): the setpoint is the origin"


@dataclass(frozen=True, eq=False)
class Coordinates:
    """How a problem's state and input relate to the true ones.

    ``z = (x - x_s, u_prev - u_s)`` with the previous input only when ``S`` is
    given (else ``z = x - x_s``); the problem's input is ``u - u_s``.

    Attributes
    ----------
    x_s, u_s : ndarray
        The target state and its steady input (zeros: no setpoint).
    S : ndarray or None
        The input-rate weight matrix (``None``: no augmentation).
    how : str
        How ``u_s`` was found (:class:`~hcmpc.tracking.SteadyState`).
    model : HCMPCProblem or None
        The same problem in the model's coordinates (figures draw its sets).
    """

    x_s: np.ndarray
    u_s: np.ndarray
    S: np.ndarray | None = None
    how: str = "given"
    model: HCMPCProblem | None = field(default=None, repr=False)

    @property
    def nx(self) -> int:
        """True states."""
        return int(self.x_s.size)

    @property
    def nu(self) -> int:
        return int(self.u_s.size)

    @property
    def shifted(self) -> bool:
        """Whether the setpoint is not the origin."""
        return bool(np.any(self.x_s != 0.0) or np.any(self.u_s != 0.0))

    @property
    def augmented(self) -> bool:
        return self.S is not None

    def state_in(self, x: Any, u_prev: Any = None) -> np.ndarray:
        """The problem's state of the true state ``x`` (and previous input ``u_prev``, zeros)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.nx:
            raise ConfigError("x0", f"expected {self.nx} entries, got {x.size}")
        out = x - self.x_s
        if not self.augmented:
            return out
        p = np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, float).reshape(-1)
        if p.size != self.nu:
            raise ConfigError("cost.u_prev", f"expected {self.nu} entries (one per input), "
                                             f"got {p.size}")
        return np.concatenate([out, p - self.u_s])

    def previous_input(self, z: np.ndarray) -> np.ndarray | None:
        """The true previous input of a problem's state (``None``: not augmented)."""
        return None if not self.augmented else np.asarray(z, float)[self.nx:] + self.u_s

    def states_out(self, z: np.ndarray) -> np.ndarray:
        """True states of the problem's states (rows), the previous input dropped."""
        z = np.asarray(z, dtype=float)
        return z[..., : self.nx] + self.x_s

    def inputs_out(self, u: np.ndarray) -> np.ndarray:
        """True inputs of the problem's inputs (rows)."""
        return np.asarray(u, dtype=float) + self.u_s

    def plant_in(self, plant: Dynamics) -> Dynamics:
        """A plant model of the true state, in the problem's coordinates (shifted by the same
        ``(x_s, u_s)``, augmented with the previous input when the problem is)."""
        out = shifted_dynamics(plant, self.x_s, self.u_s) if self.shifted else plant
        return augmented_dynamics(out) if self.augmented else out

    def true_solution(self, sol: Solution) -> Solution:
        """An open-loop solution with true states and inputs (for figures)."""
        return dataclasses.replace(sol, states=self.states_out(sol.states),
                                   inputs=self.inputs_out(sol.inputs),
                                   x0=self.states_out(sol.x0))

    def true_result(self, res: ClosedLoopResult) -> ClosedLoopResult:
        """``res`` with true states and inputs; costs, values and convergence stay the
        problem's (``J`` of the deviations, ``residual_norm = ||z_K||``, the error to the target)."""
        failed = None if res.failed_state is None else self.states_out(res.failed_state)
        measured = res.measured_states
        return dataclasses.replace(
            res, states=self.states_out(res.states), inputs=self.inputs_out(res.inputs),
            failed_state=failed,
            measured_states=self.states_out(measured) if measured.size else measured)

    def describe(self) -> str:
        """One sentence: which coordinates a certificate of the problem is in."""
        parts = []
        if self.shifted:
            parts.append(f"shifted coordinates x - x_s, u - u_s about the target x_s = "
                         f"{self.x_s.tolist()}, u_s = {self.u_s.tolist()} ({self.how}); the "
                         "bounds are on the cost of the deviations")
        if self.augmented:
            parts.append("the augmented system z = (x, u_prev) of the input-rate term "
                         f"(S = diag {np.diag(self.S).tolist()}): the certificates apply to it")
        return "; ".join(parts) or MODEL

    def to_dict(self) -> dict[str, Any]:
        """The JSON of the report's ``coordinates`` key."""
        return {"system": ("shifted" if self.shifted else "model")
                + (", augmented" if self.augmented else ""),
                "x_s": self.x_s.tolist(), "u_s": self.u_s.tolist(),
                "S": None if self.S is None else self.S.tolist(), "statement": self.describe()}


def coordinates_of(problem: Any) -> Coordinates | None:
    """The coordinates of ``problem`` (``None``: the model's own, or no HC-MPC problem)."""
    return getattr(problem, "coordinates", None)


def coordinates_dict(problem: Any) -> dict[str, Any]:
    """The ``coordinates`` of a report on ``problem`` (its model's own when it has none)."""
    coords = coordinates_of(problem)
    if coords is None:
        return {"system": "model", "x_s": None, "u_s": None, "S": None, "statement": MODEL}
    return coords.to_dict()


def _rebuilt(problem: HCMPCProblem, coords: Coordinates, **parts: Any) -> HCMPCProblem:
    from hcmpc.problem import HCMPCProblem

    given = {"dynamics": problem.dynamics, "cost": problem.cost, "inputs": problem.inputs,
             "X1": problem.X1, "X2": problem.X2, **parts}
    return HCMPCProblem(given["dynamics"], given["cost"], given["inputs"], given["X1"],
                        given["X2"], problem.N, problem.Ntilde, soft_X1=problem.soft_X1,
                        soft_X2=problem.soft_X2, coordinates=coords)


def track(problem: HCMPCProblem, x: Any, u: Any = None) -> HCMPCProblem:
    """``problem`` in shifted coordinates about the target ``x`` (steady input ``u`` or computed).

    Parameters
    ----------
    problem : HCMPCProblem
        In the model's coordinates (not already shifted or augmented).
    x : array_like
        Target state ``x_s``.
    u : array_like, optional
        Its steady input ``u_s`` (default: :func:`~hcmpc.tracking.steady_state`).

    Returns
    -------
    HCMPCProblem
        Dynamics ``f(x~ + x_s, u~ + u_s) - x_s``, the same cost (now on the
        deviations), ``U - u_s``, ``X1 - x_s``, ``X2 - x_s``, with
        :attr:`~hcmpc.problem.HCMPCProblem.coordinates`.

    Raises
    ------
    ConfigError
        Naming ``target.x`` or ``target.u`` (:func:`~hcmpc.tracking.steady_state`).
    """
    if problem.coordinates is not None:
        raise ConfigError("target", "the problem is already written in other coordinates; "
                                    "give the target to the problem in model coordinates")
    steady: SteadyState = steady_state(problem.dynamics, problem.inputs, problem.X1, x, u)
    coords = Coordinates(steady.x, steady.u, how=steady.how, model=problem)
    return _rebuilt(problem, coords, dynamics=shifted_dynamics(problem.dynamics, steady.x,
                                                              steady.u),
                    inputs=shifted_set(problem.inputs, steady.u),
                    X1=shifted_set(problem.X1, steady.x), X2=shifted_set(problem.X2, steady.x))


def rate_matrix(S: Any, nu: int) -> np.ndarray:
    """``S`` as an ``nu x nu`` symmetric positive semidefinite matrix (a flat array: its diagonal)."""
    W = np.asarray(S, dtype=float)
    W = np.diag(W.reshape(-1)) if W.ndim <= 1 else W
    if W.shape != (nu, nu) or not np.all(np.isfinite(W)):
        raise ConfigError("cost.S", f"expected {nu} weights (one per input) or an {nu}x{nu} "
                                    f"matrix, got shape {np.shape(S)}")
    if not np.allclose(W, W.T) or float(np.min(np.linalg.eigvalsh(W))) < 0.0:
        raise ConfigError("cost.S", "must be symmetric positive semidefinite (weights >= 0)")
    return W


def with_input_rate(problem: HCMPCProblem, S: Any) -> HCMPCProblem:
    """``problem`` with the input-rate term ``(u_k - u_{k-1})' S (u_k - u_{k-1})``.

    The state becomes ``z = (x, u_prev)`` with ``z+ = (f(x, u), u)``, the cost
    ``l(x, u) + (u - u_prev)' S (u - u_prev)`` (a general cost: the problem is
    solved by an NLP backend), and the sets ``X1 x U``, ``X2 x U``. Start a
    closed loop from :meth:`Coordinates.state_in` with the previous input.
    """
    base = problem.coordinates or Coordinates(np.zeros(problem.nx), np.zeros(problem.nu),
                                              model=problem)
    if base.augmented:
        raise ConfigError("cost.S", "the problem already has an input-rate term")
    W = rate_matrix(S, problem.nu)
    coords = dataclasses.replace(base, S=W)
    U = problem.inputs
    return _rebuilt(problem, coords, dynamics=augmented_dynamics(problem.dynamics),
                    cost=augmented_cost(problem.cost, W, problem.nx),
                    X1=augmented_set(problem.X1, U), X2=augmented_set(problem.X2, U))
