"""The steady state ``(x_s, u_s)`` of a setpoint, computed and checked.

A target state ``x_s`` is reachable as an equilibrium when some input holds it:
``f(x_s, u_s) = x_s``. For a linear model that is the linear system

.. math:: (A - I) x_s + B u_s = 0,

solved for ``u_s`` by least squares (the least-norm solution when it is not
unique); for a nonlinear model a root solve of ``f(x_s, u) - x_s = 0`` in
``u`` (Gauss-Newton, :func:`scipy.optimize.least_squares` with the CasADi
Jacobian). The pair is then checked: an equilibrium to :data:`EQUILIBRIUM_TOL`,
``x_s`` in the interior of ``X1`` (the shifted problem needs ``0`` in ``X1 -
x_s``, Section II, and a neighbourhood of it for Assumption 3), ``u_s`` in
``U``. Errors are :class:`~hcmpc.exceptions.ConfigError` naming ``target.x``
or ``target.u``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.models.dynamics import Dynamics, LinearDynamics
from hcmpc.sets.base import Constraint
from hcmpc.sets.polyhedral import Box, Polytope

#: largest ``||f(x_s, u_s) - x_s||`` (relative to ``1 + ||x_s||``) of an equilibrium
EQUILIBRIUM_TOL = 1e-9
#: how far inside ``X1`` the target must lie (its largest constraint residual is below minus this)
INTERIOR_MARGIN = 1e-9

__all__ = ["EQUILIBRIUM_TOL", "INTERIOR_MARGIN", "SteadyState", "steady_state"]


@dataclass(frozen=True, eq=False)
class SteadyState:
    """An equilibrium ``f(x, u) = x`` of the model, checked against ``X1`` and ``U``.

    Attributes
    ----------
    x, u : ndarray
        The target state and its steady input.
    residual : float
        ``||f(x, u) - x||``.
    how : str
        How ``u`` was found (``"given"``, ``"least squares"``, ``"root solve"``).
    """

    x: np.ndarray
    u: np.ndarray
    residual: float
    how: str


def _vector(field: str, value: object, size: int, what: str) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise ConfigError(field, f"expected {size} numbers, got {value!r}") from err
    if out.size != size:
        raise ConfigError(field, f"expected {size} entries (one per {what}), got {out.size}")
    if not np.all(np.isfinite(out)):
        raise ConfigError(field, f"expected finite numbers, got {out.tolist()}")
    return out


def _step(dynamics: Dynamics, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.asarray(dynamics.step(x, u), dtype=float).reshape(-1)


def _least_squares_input(dynamics: Dynamics, x: np.ndarray) -> tuple[np.ndarray, str]:
    """The input that best holds ``x``: least-norm least squares (linear) or a root solve."""
    if isinstance(dynamics, LinearDynamics):
        rhs = -(dynamics.A - np.eye(dynamics.nx)) @ x
        u, *_ = np.linalg.lstsq(dynamics.B, rhs, rcond=None)
        return u, "least squares"
    import casadi as ca
    from scipy.optimize import least_squares

    us = ca.SX.sym("u", dynamics.nu)
    res = dynamics.casadi_function()(ca.DM(x), us) - ca.DM(x)
    fun = ca.Function("r", [us], [res, ca.jacobian(res, us)])

    def residual(u: np.ndarray) -> np.ndarray:
        return np.asarray(fun(u)[0], dtype=float).reshape(-1)

    def jacobian(u: np.ndarray) -> np.ndarray:
        return np.asarray(fun(u)[1], dtype=float).reshape(dynamics.nx, dynamics.nu)

    sol = least_squares(residual, np.zeros(dynamics.nu), jac=jacobian, xtol=1e-15, ftol=1e-15,
                        gtol=1e-15, max_nfev=200)
    return np.asarray(sol.x, dtype=float), "root solve"


def _interior_violation(X1: Constraint, x: np.ndarray) -> float:
    """The largest constraint residual of ``x`` in ``X1`` (negative: strictly inside)."""
    return float(np.max(np.asarray(X1.residual(x), dtype=float), initial=-np.inf))


def steady_state(dynamics: Dynamics, inputs: Box | Polytope, X1: Constraint, x: object,
                 u: object = None) -> SteadyState:
    """The checked steady state of target ``x`` (and steady input ``u``, if given).

    Parameters
    ----------
    dynamics : Dynamics
    inputs : Box or Polytope
        ``U``: the steady input must lie in it.
    X1 : Constraint
        The near-term set: the target must lie in its interior.
    x : array_like
        Target state, ``nx`` entries.
    u : array_like, optional
        Steady input, ``nu`` entries (default: computed from ``x``).

    Raises
    ------
    ConfigError
        ``target.x`` of the wrong length, not an equilibrium for any input, or
        not in the interior of ``X1``; ``target.u`` of the wrong length, not
        holding ``x``, or outside ``U``.
    """
    nx, nu = dynamics.nx, dynamics.nu
    xs = _vector("target.x", x, nx, "state")
    if u is None:
        us, how = _least_squares_input(dynamics, xs)
    else:
        us, how = _vector("target.u", u, nu, "input"), "given"
    residual = float(np.linalg.norm(_step(dynamics, xs, us) - xs))
    if not np.isfinite(residual) or residual > EQUILIBRIUM_TOL * (1.0 + float(np.linalg.norm(xs))):
        if how == "given":
            raise ConfigError("target.u", (
                f"(x, u) = ({xs.tolist()}, {us.tolist()}) is not an equilibrium of the model: "
                f"||f(x, u) - x|| = {residual:.3g}; leave target.u out to compute it from x"))
        raise ConfigError("target.x", (
            f"{xs.tolist()} is not reachable as an equilibrium: no input holds it (the best, "
            f"u = {us.tolist()} by {how}, leaves ||f(x, u) - x|| = {residual:.3g}); choose a "
            "steady state of the model (linear: (A - I) x + B u = 0 for some u)"))
    worst = _interior_violation(X1, xs)
    if not worst < -INTERIOR_MARGIN:
        where = "outside X1" if worst > 0 else "on the boundary of X1"
        raise ConfigError("target.x", (
            f"{xs.tolist()} lies {where} (largest constraint residual {worst:.3g}); the target "
            "must lie in the interior of X1 (the shifted X1 - x_s must contain a neighbourhood "
            "of 0)"))
    if not inputs.contains(us):
        raise ConfigError("target.u", (
            f"the steady input u_s = {us.tolist()} ({how}) lies outside U (violation "
            f"{inputs.violation(us):.3g}): the input set cannot hold the target x = "
            f"{xs.tolist()}"))
    return SteadyState(xs, us, residual, how)
