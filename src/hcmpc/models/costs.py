"""Stage costs ``l(x, u)`` (Assumption 1: continuous and positive definite)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError, check_finite


class StageCost:
    """Base class: subclasses provide ``nx``, ``nu`` and :meth:`casadi_function`."""

    nx: int
    nu: int

    @property
    def is_quadratic(self) -> bool:
        return False

    def casadi_function(self) -> ca.Function:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, x: np.ndarray, u: np.ndarray) -> float:
        return float(self.casadi_function()(np.asarray(x, float), np.asarray(u, float)))


def _check_pd(field_name: str, M: np.ndarray) -> np.ndarray:
    """Square, symmetric, positive definite; a vector is read as a diagonal."""
    M = check_finite(field_name, M)
    if M.ndim == 0:
        M = M.reshape(1, 1)
    if M.ndim == 1:
        M = np.diag(M)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise ConfigError(field_name, f"expected a square matrix, got shape {M.shape}")
    if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12):
        raise ConfigError(field_name, "must be symmetric")
    sym = 0.5 * M + 0.5 * M.T
    if not np.all(np.isfinite(sym)):
        raise ConfigError(field_name, "entries are too large to use (overflow)")
    eig_min = float(np.min(np.linalg.eigvalsh(sym)))
    if eig_min <= 0.0:
        raise ConfigError(
            field_name,
            f"must be positive definite (Assumption 1 needs l positive definite); smallest "
            f"eigenvalue is {eig_min:.3g}",
        )
    return sym


@dataclass(frozen=True, eq=False)
class QuadraticCost(StageCost):
    """``l(x, u) = x' Q x + u' R u`` with ``Q, R`` positive definite."""

    Q: np.ndarray
    R: np.ndarray
    nx: int = field(init=False)
    nu: int = field(init=False)
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        Q = _check_pd("Q", self.Q)
        R = _check_pd("R", self.R)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "nx", int(Q.shape[0]))
        object.__setattr__(self, "nu", int(R.shape[0]))
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        expr = ca.bilin(ca.DM(Q), x, x) + ca.bilin(ca.DM(R), u, u)
        object.__setattr__(self, "_fun", ca.Function("l", [x, u], [expr], ["x", "u"], ["l"]))

    @property
    def is_quadratic(self) -> bool:
        return True

    def casadi_function(self) -> ca.Function:
        return self._fun

    def __call__(self, x, u) -> float:
        x = np.asarray(x, float).reshape(-1)
        u = np.asarray(u, float).reshape(-1)
        return float(x @ self.Q @ x + u @ self.R @ u)


@dataclass(frozen=True, eq=False)
class GeneralCost(StageCost):
    """A general stage cost ``l(x, u)`` given as a CasADi function or callable.

    Positive definiteness cannot be checked symbolically; it is spot-checked
    at the origin (``l(0, 0) = 0``) and the caller is responsible for the rest.
    """

    l: Callable | ca.Function
    nx: int
    nu: int
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        try:
            expr = ca.vertcat(self.l(x, u))
        except Exception as err:
            raise ConfigError("l", f"could not evaluate on symbolic (x, u): {err}") from err
        if expr.shape != (1, 1):
            raise ConfigError("l", f"must return a scalar, returned shape {expr.shape}")
        fun = ca.Function("l", [x, u], [expr], ["x", "u"], ["l"])
        at_origin = float(fun(np.zeros(self.nx), np.zeros(self.nu)))
        if abs(at_origin) > 1e-12:
            raise ConfigError("l", f"must vanish at the origin (Assumption 1), l(0,0) = {at_origin}")
        object.__setattr__(self, "_fun", fun)

    def casadi_function(self) -> ca.Function:
        return self._fun
