"""Nonlinear and composite constraints: keep-out balls, norm bounds, ``g(x) <= 0``,
intersections and the discrete-time CBF condition."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError, check_finite
from hcmpc.sets.base import AffineRows, Constraint, affine_expressions


def _selector(field_name: str, C, dim: int | None) -> np.ndarray:
    C = check_finite(field_name, C)
    if C.ndim == 1:
        C = C.reshape(1, -1)
    if C.ndim != 2 or (dim is not None and C.shape[1] != dim):
        raise ConfigError(field_name, f"expected a matrix with {dim} columns, got shape {C.shape}")
    return C


@dataclass(frozen=True, eq=False)
class KeepOutBall(Constraint):
    """Nonconvex keep-out ball ``||C x - center||^2 >= radius^2 + margin``.

    With ``C`` selecting the position this is the obstacle constraint of
    eq:state_ctr (``r_obs = radius``, ``epsilon = margin``).
    """

    C: np.ndarray
    center: np.ndarray
    radius: float
    margin: float = 0.0
    name: str = "keep_out"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        C = _selector(f"{self.name}.C", self.C, None)
        center = check_finite(f"{self.name}.center", self.center).reshape(-1)
        if center.size != C.shape[0]:
            raise ConfigError(
                f"{self.name}.center", f"expected {C.shape[0]} entries (rows of C), got {center.size}"
            )
        if not np.isfinite(self.radius) or self.radius < 0:
            raise ConfigError(f"{self.name}.radius", f"expected a finite value >= 0, got {self.radius}")
        if not np.isfinite(self.margin) or self.margin < 0:
            raise ConfigError(f"{self.name}.margin", f"expected a finite value >= 0, got {self.margin}")
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "dim", int(C.shape[1]))

    @property
    def is_affine(self) -> bool:
        return False

    def expressions(self, x_prev, x):
        d = ca.mtimes(ca.DM(self.C), x) - ca.DM(self.center)
        return ca.vertcat(self.radius**2 + self.margin - ca.sumsqr(d))

    def distance(self, x: np.ndarray) -> float:
        """Euclidean distance of ``C x`` to the centre."""
        return float(np.linalg.norm(self.C @ np.asarray(x, dtype=float) - self.center))


@dataclass(frozen=True, eq=False)
class NormBound(Constraint):
    """Convex Euclidean bound ``||C x||_2 <= radius`` (written squared for smoothness)."""

    C: np.ndarray
    radius: float
    name: str = "norm_bound"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        C = _selector(f"{self.name}.C", self.C, None)
        if not np.isfinite(self.radius) or self.radius <= 0:
            raise ConfigError(f"{self.name}.radius", f"expected a finite value > 0, got {self.radius}")
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "dim", int(C.shape[1]))

    @property
    def is_affine(self) -> bool:
        return False

    def expressions(self, x_prev, x):
        return ca.vertcat(ca.sumsqr(ca.mtimes(ca.DM(self.C), x)) - self.radius**2)


@dataclass(frozen=True, eq=False)
class NonlinearConstraint(Constraint):
    """General constraint ``g(x) <= 0`` given as a CasADi function or a callable.

    Parameters
    ----------
    g : casadi.Function or callable
        Maps a state column to a column of constraint values.
    dim : int
        State dimension.
    """

    g: Callable | ca.Function
    dim: int
    name: str = "g"
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if int(self.dim) < 1:
            raise ConfigError(f"{self.name}.dim", f"expected >= 1, got {self.dim}")
        x = ca.SX.sym("x", int(self.dim))
        try:
            out = self.g(x)
            if isinstance(out, (list, tuple)):
                out = out[0] if len(out) == 1 else ca.vertcat(*out)
            out = ca.vertcat(out)
        except Exception as err:
            raise ConfigError(self.name, f"could not evaluate g on a symbolic state: {err}") from err
        object.__setattr__(self, "_fun", ca.Function("g", [x], [out]))

    @property
    def is_affine(self) -> bool:
        return False

    def expressions(self, x_prev, x):
        return self._fun(x)


@dataclass(frozen=True, eq=False)
class Intersection(Constraint):
    """Intersection of constraints on the same state."""

    parts: tuple[Constraint, ...]
    name: str = "intersection"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        if not parts:
            raise ConfigError(self.name, "an intersection needs at least one constraint")
        dims = {p.dim for p in parts}
        if len(dims) != 1:
            raise ConfigError(self.name, f"all parts must have the same dimension, got {sorted(dims)}")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "dim", dims.pop())

    @property
    def is_affine(self) -> bool:
        return all(p.is_affine for p in self.parts)

    @property
    def links_previous(self) -> bool:
        return any(p.links_previous for p in self.parts)

    def affine_rows(self) -> AffineRows:
        if not self.is_affine:
            raise TypeError("intersection has nonlinear parts")
        return AffineRows.stack([p.affine_rows() for p in self.parts], self.dim)

    def expressions(self, x_prev, x):
        return ca.vertcat(*[p.expressions(x_prev, x) for p in self.parts])

    def residual(self, x, x_prev=None):
        return np.concatenate([p.residual(x, x_prev) for p in self.parts])


@dataclass(frozen=True, eq=False)
class CBFConstraint(Constraint):
    """Discrete-time control-barrier condition ``h(x_j) >= (1 - gamma) h(x_{j-1})``.

    It links consecutive predicted states, so on the first predicted state it
    reads the measured state. ``h`` is affine (``h(x) = a x + b``, one row per
    barrier) or a CasADi-traceable callable.

    Parameters
    ----------
    gamma : float
        Decay rate in (0, 1].
    a, b : array_like, optional
        Affine barrier ``h(x) = a x + b`` (``a`` of shape (m, n)).
    h : callable, optional
        Nonlinear barrier, used when ``a``/``b`` are not given.
    dim : int, optional
        State dimension (needed with ``h``).
    """

    gamma: float
    a: np.ndarray | None = None
    b: np.ndarray | None = None
    h: Callable | None = None
    dim: int = 0
    name: str = "cbf"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gamma) and 0.0 < self.gamma <= 1.0):
            raise ConfigError(f"{self.name}.gamma", f"expected a value in (0, 1], got {self.gamma}")
        if self.a is not None:
            a = _selector(f"{self.name}.a", self.a, None)
            b = check_finite(f"{self.name}.b", 0.0 if self.b is None else self.b).reshape(-1)
            if b.size == 1 and a.shape[0] > 1:
                b = np.full(a.shape[0], float(b[0]))
            if b.size != a.shape[0]:
                raise ConfigError(f"{self.name}.b", f"expected {a.shape[0]} entries, got {b.size}")
            object.__setattr__(self, "a", a)
            object.__setattr__(self, "b", b)
            object.__setattr__(self, "dim", int(a.shape[1]))
        elif self.h is None:
            raise ConfigError(self.name, "give either the affine barrier (a, b) or a callable h")
        elif int(self.dim) < 1:
            raise ConfigError(f"{self.name}.dim", "a nonlinear barrier needs the state dimension")

    @property
    def is_affine(self) -> bool:
        return self.a is not None

    @property
    def links_previous(self) -> bool:
        return True

    def affine_rows(self) -> AffineRows:
        if self.a is None:
            raise TypeError("nonlinear CBF barrier is not affine")
        b = np.asarray(self.b, dtype=float)  # set with a in __post_init__
        # (1-gamma)(a x_prev + b) - (a x + b) <= 0
        return AffineRows((1.0 - self.gamma) * self.a, -self.a, self.gamma * b)

    def barrier(self, x):
        """Value of ``h`` (numeric or symbolic)."""
        if self.a is not None:
            if isinstance(x, (ca.MX, ca.SX)):
                return ca.mtimes(ca.DM(self.a), x) + ca.DM(self.b)
            return self.a @ np.asarray(x, dtype=float) + self.b
        return self.h(x)

    def expressions(self, x_prev, x):
        if self.a is not None:
            return affine_expressions(self.affine_rows(), x_prev, x)
        return ca.vertcat((1.0 - self.gamma) * self.h(x_prev) - self.h(x))

    def residual(self, x, x_prev=None):
        if self.a is not None or x_prev is None:
            return super().residual(x, x_prev)
        hp = np.asarray(ca.DM(self.barrier(ca.DM(x_prev)))).reshape(-1)
        hx = np.asarray(ca.DM(self.barrier(ca.DM(x)))).reshape(-1)
        return (1.0 - self.gamma) * hp - hx
