"""Proposition 4 (prop:delta_bd): delta from a holding input, eq:deltaeq.

At a switching state ``x_s`` the bridge applies ``u0`` with
``z_s = f(x_s, u0) in X1`` and then ``u1`` with ``f(z_s, u1) = x_d^*(2|x_s)``
(``x_d^*`` the optimiser of ``V_Ntilde(x_s)``); the ratio

.. math:: \\rho(x_s) = \\frac{l(x_s, u_0) + l(z_s, u_1)}{\\min_{v \\in U} l(x_s, v)}

gives the local constant ``c = sup_{0 < ||x_s|| <= eps} rho`` (eq:eps) and
``delta = max{c - 1, sup_{||x_s|| >= eps} rho - 1}`` (eq:deltaeq).
For linear dynamics the default bridge is one-step holding, ``z_s = x_s``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.evidence.estimate import sample_states
from hcmpc.certificates.evidence.evidence import Extreme
from hcmpc.certificates.evidence.exact1d import ExplicitSolvers, exact_ratio_1d, merge
from hcmpc.certificates.formulas.closed_form import holdability_quadratic_delta
from hcmpc.certificates.formulas.conditions import NotApplicable
from hcmpc.controller import HCMPC
from hcmpc.models.costs import QuadraticCost
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.sets.polyhedral import Box
from hcmpc.solvers.base import BuiltSolver

#: (x_s, target) -> (u0, z_s, u1) or None where no bridge exists
Bridge = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray] | None]


def linear_holding_bridge(mpc: HCMPC) -> Bridge:
    """One-step holding bridge ``z_s = x_s`` for linear dynamics (least squares)."""
    dyn = mpc.problem.dynamics
    if not isinstance(dyn, LinearDynamics):
        raise TypeError("the default holding bridge needs linear dynamics; pass bridge=")
    A, B = dyn.A, dyn.B

    def bridge(x_s: np.ndarray, target: np.ndarray):
        u0, *_ = np.linalg.lstsq(B, x_s - A @ x_s, rcond=None)
        u1, *_ = np.linalg.lstsq(B, target - A @ x_s, rcond=None)
        if np.linalg.norm(A @ x_s + B @ u0 - x_s) > 1e-9 * (1 + np.linalg.norm(x_s)):
            return None
        if np.linalg.norm(A @ x_s + B @ u1 - target) > 1e-9 * (1 + np.linalg.norm(target)):
            return None
        return u0, x_s, u1

    return bridge


def linear_two_step_bridge(mpc: HCMPC) -> Bridge:
    """Two-step bridge through ``z_s = A x_s + B u0`` for linear dynamics.

    Solves ``A^2 x_s + A B u0 + B u1 = x_d^*(2|x_s)`` (least squares, rejected
    unless exact). When ``[AB B]`` is square and invertible (the double
    integrator) the bridge is unique and equals the first two steps of the
    optimiser of ``V_Ntilde(x_s)``, so it exists exactly where
    ``x_d^*(1|x_s) in X1``.
    """
    dyn = mpc.problem.dynamics
    if not isinstance(dyn, LinearDynamics):
        raise TypeError("the two-step bridge needs linear dynamics; pass bridge=")
    A, B = dyn.A, dyn.B
    M = np.hstack([A @ B, B])
    nu = B.shape[1]

    def bridge(x_s: np.ndarray, target: np.ndarray):
        rhs = target - A @ A @ x_s
        sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        if np.linalg.norm(M @ sol - rhs) > 1e-9 * (1.0 + np.linalg.norm(target)):
            return None
        u0, u1 = sol[:nu], sol[nu:]
        return u0, A @ x_s + B @ u0, u1

    return bridge


def default_bridge(mpc: HCMPC) -> tuple[Bridge, str]:
    """One-step holding where ``B u = (I - A) x`` is solvable for every ``x``, else two steps."""
    dyn = mpc.problem.dynamics
    if not isinstance(dyn, LinearDynamics):
        raise TypeError("no default bridge for nonlinear dynamics; pass bridge=")
    A, B = dyn.A, dyn.B
    I_A = np.eye(dyn.nx) - A
    if np.linalg.matrix_rank(np.hstack([B, I_A])) == np.linalg.matrix_rank(B):
        return linear_holding_bridge(mpc), "one-step holding (z_s = x_s)"
    return linear_two_step_bridge(mpc), "two-step bridge (z_s = A x_s + B u0)"


def min_stage_cost(mpc: HCMPC, x: np.ndarray) -> float:
    """``min_{v in U} l(x, v)``; ``x'Qx`` for a quadratic cost with ``0 in U``."""
    cost = mpc.problem.cost
    if isinstance(cost, QuadraticCost):
        return float(x @ cost.Q @ x)
    raise TypeError("min_v l(x, v) is implemented for quadratic costs only")


def holdability_ratio(mpc: HCMPC, x_s: np.ndarray, bridge: Bridge,
                      uc_solver: BuiltSolver | None = None) -> tuple[float, float] | None:
    """``(l(x_s,u0) + l(z_s,u1), min_v l(x_s,v))``, or None without an admissible bridge.

    ``uc_solver`` solves ``V_Ntilde`` (default: the controller's auxiliary solver).
    """
    uc = (uc_solver or mpc.uc(mpc.Ntilde)).solve(x_s, check=False)
    if not uc.success:
        return None
    found = bridge(x_s, uc.states[2])
    if found is None:
        return None
    u0, z_s, u1 = found
    U = mpc.problem.inputs
    if not (U.contains(u0) and U.contains(u1) and mpc.problem.X1.violation(z_s, x_s) <= 1e-9):
        return None
    cost = mpc.problem.cost
    return cost(x_s, u0) + cost(z_s, u1), min_stage_cost(mpc, x_s)


@dataclass(frozen=True)
class HoldabilityResult:
    """``delta`` of eq:deltaeq and what it was computed from.

    ``method`` is ``exact`` (one-dimensional LQ problems: exhaustive over the
    partition), ``trajectory`` (the switching states a closed loop visits) or
    ``estimate`` (sampled; not a guarantee).
    """

    c: float  # local constant of eq:eps (>= 1)
    far_sup: float | None  # sup of the ratio for ||x_s|| >= eps (None: no such x_s)
    delta: float  # eq:deltaeq
    c_state: np.ndarray | None
    method: str
    n_states: int
    n_without_bridge: int


def _combine(near: Extreme, far: Extreme, c: float | None) -> tuple[float, float | None, float]:
    """``(c, far sup, delta)`` of eq:deltaeq from the near and far extremes."""
    near_sup = near.sup.value if near.sup.available else 1.0
    c_value = max(1.0, near_sup) if c is None else float(c)
    far_sup = far.sup.value if far.sup.available else None
    delta = max(c_value - 1.0, far_sup - 1.0) if far_sup is not None else c_value - 1.0
    return c_value, far_sup, delta


def holdability_delta(mpc: HCMPC, epsilon: float, c: float | None = None,
                      bridge: Bridge | None = None, x_s_range: tuple[float, float] | None = None,
                      n_samples: int = 256, seed: int = 0) -> HoldabilityResult:
    """``delta`` of Proposition 4 over ``X1``.

    Parameters
    ----------
    epsilon : float
        Radius splitting the local constant from the far supremum.
    c : float, optional
        A known local constant (``--holdability-c``); computed over
        ``0 < ||x_s|| <= eps`` in ``X1`` when omitted, as the paper does.
    bridge : callable, optional
        ``(x_s, x_d^*(2|x_s)) -> (u0, z_s, u1)``; default :func:`default_bridge`.
    x_s_range : (float, float), optional
        In one dimension, the range of switching states reached from ``X1``
        (the far supremum is taken over it); default all of ``X1``.
    n_samples, seed : int
        Samples of ``X1`` in more than one dimension (the result is then an estimate).
    """
    bridge = bridge or default_bridge(mpc)[0]
    X1 = mpc.problem.X1
    if isinstance(X1, Box) and X1.dim == 1 and mpc.problem.nx == 1 and \
            mpc.problem.hc().is_linear_quadratic:
        lo, hi = float(X1.lower[0]), float(X1.upper[0])
        reach = x_s_range or (lo, hi)
        explicit = ExplicitSolvers(mpc)
        uc = explicit.install(("uc", mpc.Ntilde))
        if uc is None:
            raise NotApplicable(f"V_{mpc.Ntilde} is infeasible on X1")
        fn = lambda t: holdability_ratio(mpc, np.array([t]), bridge, uc)
        breaks = list(uc.breakpoints)
        near_cells = merge([max(lo, -epsilon), min(hi, epsilon), 0.0] +
                           [b for b in breaks if abs(b) <= epsilon])
        near = exact_ratio_1d(fn, near_cells)
        far = Extreme()
        # the reachable switching states with ||x_s|| >= eps: up to two intervals of X1
        for a, b in ((reach[0], min(reach[1], -epsilon)), (max(reach[0], epsilon), reach[1])):
            if b < a:
                continue
            if b > a:
                part = exact_ratio_1d(fn, merge([a, b] + [p for p in breaks if a < p < b]))
            else:  # a single point (e.g. eps equal to the bound of X1)
                part = Extreme()
                pair = fn(a)
                if pair is not None and pair[1] > 0:
                    part.update(pair[0] / pair[1], np.array([a]))
            far.n_states += part.n_states
            far.n_failed += part.n_failed
            if part.sup.available:
                far.sup.update(part.sup.value, part.sup.witness_state)  # type: ignore[arg-type]
        method, n_states = "exact", near.n_states + far.n_states
        n_without = near.n_failed + far.n_failed
    else:
        near, far = Extreme(), Extreme()
        states = sample_states(X1, n_samples, seed)
        n_without = 0
        for x in states:
            pair = holdability_ratio(mpc, x, bridge)
            if pair is None or pair[1] <= 0:
                n_without += 1
                continue
            (near if np.linalg.norm(x) <= epsilon else far).update(pair[0] / pair[1], x)
        method, n_states = "estimate", len(states)
    c_value, far_sup, delta = _combine(near, far, c)
    return HoldabilityResult(c_value, far_sup, delta, near.sup.witness_state, method, n_states,
                             n_without)


def holdability_delta_along(mpc: HCMPC, switching_states: list[np.ndarray],
                            epsilon: float | None = None, c: float | None = None,
                            bridge: Bridge | None = None,
                            threshold: float = 1e-5) -> HoldabilityResult:
    """eq:deltaeq over the switching states a closed loop visits (a posteriori).

    States with ``min_v l(x_s, v)`` below ``threshold`` are skipped. Without
    ``epsilon`` every state counts towards the far supremum
    (``delta = max(c, sup rho) - 1``).

    Raises
    ------
    NotApplicable
        A visited ``x_s`` has no admissible bridge, or no state is above the threshold.
    """
    bridge = bridge or default_bridge(mpc)[0]
    near, far = Extreme(), Extreme()
    without = 0
    for x_s in switching_states:
        if min_stage_cost(mpc, x_s) < threshold:
            continue
        pair = holdability_ratio(mpc, x_s, bridge)
        if pair is None:
            without += 1
            continue
        near_state = epsilon is not None and np.linalg.norm(x_s) <= epsilon
        (near if near_state else far).update(pair[0] / pair[1], x_s)
    if without:
        raise NotApplicable(f"no admissible bridge at {without} of the visited switching states "
                            "(z_s or u0, u1 would leave X1 or U)")
    if near.empty and far.empty:
        raise NotApplicable("no switching state above the denominator threshold")
    c_value, far_sup, delta = _combine(near, far, c)
    n = near.n_states + far.n_states
    return HoldabilityResult(c_value, far_sup, delta, near.sup.witness_state, "trajectory", n,
                             without)


def quadratic_delta(mpc: HCMPC, c: float, epsilon: float) -> float:
    """Quadratic specialisation of Proposition 4 (``z_s = x_s``, ``0 in U``)."""
    cost = mpc.problem.cost
    if not isinstance(cost, QuadraticCost):
        raise TypeError("the quadratic specialisation needs l = x'Qx + u'Ru")
    U = mpc.problem.inputs
    if not isinstance(U, Box):
        raise TypeError("max_u u'Ru is implemented for box input sets")
    # a convex quadratic attains its maximum over a box at a vertex
    corners = np.array(np.meshgrid(*[[lo, hi] for lo, hi in zip(U.lower, U.upper)])).reshape(
        U.dim, -1
    ).T
    max_input_cost = max(float(u @ cost.R @ u) for u in corners)
    return holdability_quadratic_delta(c, cost.Q, max_input_cost, epsilon)
