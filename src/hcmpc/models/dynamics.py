"""Discrete-time dynamics ``x+ = f(x, u)`` (eq:system).

Three kinds: linear ``(A, B)``, nonlinear discrete-time (a CasADi function or
a callable on CasADi symbols) and continuous-time ``dx/dt = f(x, u)``
discretised with RK4 over a sample time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError, check_finite


def _trace(field_name: str, fun: Callable | ca.Function, nx: int, nu: int) -> ca.Function:
    """Turn a user function of (x, u) into a CasADi Function and check its output size."""
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    try:
        out = fun(x, u)
        if isinstance(out, (list, tuple)):
            out = ca.vertcat(*out)
        out = ca.vertcat(out)
    except Exception as err:
        raise ConfigError(field_name, f"could not evaluate on symbolic (x, u): {err}") from err
    if out.shape != (nx, 1):
        raise ConfigError(
            field_name, f"must return {nx} values (one per state), returned shape {out.shape}"
        )
    return ca.Function("f", [x, u], [out], ["x", "u"], ["x_next"])


class Dynamics:
    """Base class: subclasses provide ``nx``, ``nu`` and :meth:`casadi_function`."""

    nx: int
    nu: int

    @property
    def is_linear(self) -> bool:
        return False

    def casadi_function(self) -> ca.Function:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of the discrete-time dynamics, numerically."""
        out = self.casadi_function()(np.asarray(x, float), np.asarray(u, float))
        return np.asarray(out, dtype=float).reshape(-1)


@dataclass(frozen=True, eq=False)
class LinearDynamics(Dynamics):
    """``x+ = A x + B u``."""

    A: np.ndarray
    B: np.ndarray
    nx: int = field(init=False)
    nu: int = field(init=False)
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        A = check_finite("model.A", self.A)
        B = check_finite("model.B", self.B)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ConfigError("model.A", f"expected a square matrix, got shape {A.shape}")
        if B.ndim == 1:
            B = B.reshape(-1, 1)
        if B.ndim != 2 or B.shape[0] != A.shape[0]:
            raise ConfigError(
                "model.B", f"expected {A.shape[0]} rows (the size of A), got shape {B.shape}"
            )
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "nx", int(A.shape[0]))
        object.__setattr__(self, "nu", int(B.shape[1]))
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        fun = ca.Function("f", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u)])
        object.__setattr__(self, "_fun", fun)

    @property
    def is_linear(self) -> bool:
        return True

    def casadi_function(self) -> ca.Function:
        return self._fun

    def step(self, x, u):
        return self.A @ np.asarray(x, float).reshape(-1) + self.B @ np.asarray(u, float).reshape(-1)


@dataclass(frozen=True, eq=False)
class NonlinearDynamics(Dynamics):
    """Discrete-time ``x+ = f(x, u)`` from a CasADi function or a callable."""

    f: Callable | ca.Function
    nx: int
    nu: int
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_dims(self.nx, self.nu)
        object.__setattr__(self, "_fun", _trace("model.f", self.f, self.nx, self.nu))

    def casadi_function(self) -> ca.Function:
        return self._fun


@dataclass(frozen=True, eq=False)
class ContinuousDynamics(Dynamics):
    """``dx/dt = f(x, u)`` with zero-order-hold input, discretised by RK4.

    Parameters
    ----------
    f : callable or casadi.Function
        Right-hand side.
    nx, nu : int
        State and input sizes.
    dt : float
        Sample time.
    substeps : int
        RK4 steps per sample.
    """

    f: Callable | ca.Function
    nx: int
    nu: int
    dt: float
    substeps: int = 1
    _ode: ca.Function = field(init=False, repr=False)
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_dims(self.nx, self.nu)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError("model.dt", f"sample time must be > 0, got {self.dt}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError("model.substeps", f"expected an integer >= 1, got {self.substeps!r}")
        ode = _trace("model.f", self.f, self.nx, self.nu)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        h = self.dt / self.substeps
        xk = x
        for _ in range(self.substeps):
            k1 = ode(xk, u)
            k2 = ode(xk + h / 2 * k1, u)
            k3 = ode(xk + h / 2 * k2, u)
            k4 = ode(xk + h * k3, u)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        object.__setattr__(self, "_ode", ode)
        object.__setattr__(self, "_fun", ca.Function("f_rk4", [x, u], [xk], ["x", "u"], ["x_next"]))

    def casadi_function(self) -> ca.Function:
        return self._fun

    def ode(self) -> ca.Function:
        """The continuous-time right-hand side as a CasADi function."""
        return self._ode


def _check_dims(nx: object, nu: object) -> None:
    for label, value in (("model.nx", nx), ("model.nu", nu)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigError(label, f"expected an integer >= 1, got {value!r}")
