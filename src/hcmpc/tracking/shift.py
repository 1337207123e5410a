"""Sets, inputs and dynamics in shifted coordinates ``x - x_s``, ``u - u_s``.

Every map here is the change of variables ``x~ = x - x_s``, ``u~ = u - u_s``
about an equilibrium ``f(x_s, u_s) = x_s`` (:mod:`hcmpc.tracking.steady`): a
set ``X`` becomes ``X - x_s`` (a box stays a box, a polytope a polytope, an
intersection an intersection of shifted parts, any other constraint is
evaluated at ``x~ + x_s``), and the dynamics ``f~(x~, u~) = f(x~ + x_s, u~ +
u_s) - x_s`` (the same ``A``, ``B`` for a linear model, since ``(A - I) x_s +
B u_s = 0``). The augmentation with the previous input (the input-rate term)
is here as well: ``z = (x, u_prev)``, ``z+ = (f(x, u), u)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.models.costs import GeneralCost, StageCost
from hcmpc.models.dynamics import Dynamics, LinearDynamics, NonlinearDynamics
from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope

__all__ = ["Translated", "augmented_cost", "augmented_dynamics", "augmented_set",
           "shifted_dynamics", "shifted_set"]


class _ReadThrough(Constraint):
    """A constraint read through another, ``base``: affine and linking exactly when it is."""

    base: Constraint

    @property
    def is_affine(self) -> bool:
        return self.base.is_affine

    @property
    def links_previous(self) -> bool:
        return self.base.links_previous


@dataclass(frozen=True, eq=False)
class Translated(_ReadThrough):
    """``{x : x + offset in base}``: a constraint of the true state read in shifted coordinates.

    Parameters
    ----------
    base : Constraint
        The constraint on the true state (and, for linking ones, the previous state).
    offset : ndarray
        ``x_s``: the true state is ``x~ + offset``.
    """

    base: Constraint
    offset: np.ndarray
    name: str = "translated"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", np.asarray(self.offset, dtype=float).reshape(-1))
        object.__setattr__(self, "dim", self.base.dim)
        object.__setattr__(self, "name", getattr(self.base, "name", self.name))

    def affine_rows(self) -> AffineRows:
        rows = self.base.affine_rows()
        return AffineRows(rows.E_prev, rows.E, rows.e - (rows.E_prev + rows.E) @ self.offset)

    def expressions(self, x_prev, x):
        c = ca.DM(self.offset)
        return self.base.expressions(x_prev + c, x + c)


def shifted_set(s: Constraint | None, offset: np.ndarray) -> Constraint | None:
    """``s - offset`` (``None``, the domain, stays ``None``)."""
    if s is None:
        return None
    if isinstance(s, Box):
        return Box(s.lower - offset, s.upper - offset, name=s.name)
    if isinstance(s, Polytope):
        return Polytope(s.H, s.h - s.H @ offset, name=s.name)
    if isinstance(s, Intersection):
        parts = tuple(shifted_set(p, offset) for p in s.parts)
        return Intersection(parts, name=s.name)  # type: ignore[arg-type]
    return Translated(s, offset)


def shifted_dynamics(dynamics: Dynamics, x_s: np.ndarray, u_s: np.ndarray) -> Dynamics:
    """``f~(x~, u~) = f(x~ + x_s, u~ + u_s) - x_s`` (a linear model keeps its ``A``, ``B``)."""
    if isinstance(dynamics, LinearDynamics):
        return LinearDynamics(dynamics.A, dynamics.B, dt=dynamics.dt)
    f = dynamics.casadi_function()
    xs, us = ca.DM(x_s), ca.DM(u_s)
    return NonlinearDynamics(lambda x, u: f(x + xs, u + us) - xs, dynamics.nx, dynamics.nu,
                             dt=getattr(dynamics, "dt", None))


def augmented_dynamics(dynamics: Dynamics) -> Dynamics:
    """``z+ = (f(x, u), u)`` for ``z = (x, u_prev)``."""
    nx, nu = dynamics.nx, dynamics.nu
    dt = getattr(dynamics, "dt", None)
    if isinstance(dynamics, LinearDynamics):
        A = np.block([[dynamics.A, np.zeros((nx, nu))], [np.zeros((nu, nx + nu))]])
        return LinearDynamics(A, np.vstack([dynamics.B, np.eye(nu)]), dt=dt)
    f = dynamics.casadi_function()
    return NonlinearDynamics(lambda z, u: ca.vertcat(f(z[:nx], u), u), nx + nu, nu, dt=dt)


def augmented_cost(cost: StageCost, S: np.ndarray, nx: int) -> GeneralCost:
    """``l(x, u) + (u - u_prev)' S (u - u_prev)`` as a cost of ``(z, u)``, ``z = (x, u_prev)``."""
    l = cost.casadi_function()
    W = ca.DM(S)
    return GeneralCost(lambda z, u: l(z[:nx], u) + ca.bilin(W, u - z[nx:], u - z[nx:]),
                       nx + cost.nu, cost.nu)


def augmented_set(s: Constraint | None, inputs: Box | Polytope) -> Constraint | None:
    """``s x U``: the previous input of an augmented state always lies in ``U``."""
    if s is None:
        return None
    nu = inputs.dim
    if isinstance(s, Box) and isinstance(inputs, Box):
        return Box(np.concatenate([s.lower, inputs.lower]),
                   np.concatenate([s.upper, inputs.upper]), name=s.name)
    U = inputs.as_polytope() if isinstance(inputs, Box) else inputs
    if isinstance(s, (Box, Polytope)):
        P = s.as_polytope() if isinstance(s, Box) else s
        H = np.block([[P.H, np.zeros((P.H.shape[0], nu))], [np.zeros((U.H.shape[0], s.dim)), U.H]])
        return Polytope(H, np.concatenate([P.h, U.h]), name=s.name)
    return Intersection((_Lifted(s, nu), augmented_set(Box(np.full(s.dim, -np.inf),
                                                            np.full(s.dim, np.inf)), inputs)),
                        name=getattr(s, "name", "set"))  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class _Lifted(_ReadThrough):
    """A constraint on ``x`` read on ``z = (x, u_prev)``."""

    base: Constraint
    extra: int
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", self.base.dim + self.extra)

    def affine_rows(self) -> AffineRows:
        rows = self.base.affine_rows()
        pad = np.zeros((rows.count, self.extra))
        return AffineRows(np.hstack([rows.E_prev, pad]), np.hstack([rows.E, pad]), rows.e)

    def expressions(self, x_prev, x):
        n = self.base.dim
        return self.base.expressions(x_prev[:n], x[:n])
