"""Discrete-time dynamics ``x+ = f(x, u)`` (eq:system).

Three kinds: linear ``(A, B)``, nonlinear discrete-time (a CasADi function or
a callable on CasADi symbols) and continuous-time ``dx/dt = f(x, u)``
discretised with RK4 over a sample time. Every kind may carry its sample
time ``dt`` (seconds per step), which closed-loop results use for their time
axis (:attr:`hcmpc.closed_loop.ClosedLoopResult.times`).

A python-control ``StateSpace`` is accepted for linear dynamics:
:meth:`LinearDynamics.from_statespace` (discrete-time systems as they are,
continuous-time ones with an explicit sample time and discretisation method).

User functions ``f(x, u)`` are called once, on CasADi symbols (``casadi.SX``),
to build the model: write them with CasADi operations (``casadi.sin``,
``casadi.vertcat``) or plain arithmetic, not numpy functions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError, check_finite

#: discretisation methods of :meth:`LinearDynamics.from_statespace` (those of
#: ``control.StateSpace.sample``)
DISCRETISATIONS = ("zoh", "foh", "tustin", "bilinear", "euler", "backward_diff", "impulse")


def is_statespace(obj: Any) -> bool:
    """Whether ``obj`` looks like a python-control ``StateSpace`` (duck-typed)."""
    return all(hasattr(obj, name) for name in ("A", "B", "C", "D", "dt")) \
        and not isinstance(obj, Dynamics)


def check_dt(field_name: str, dt: Any) -> float | None:
    """A sample time: ``None`` (unknown) or a finite number > 0."""
    if dt is None:
        return None
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise ConfigError(field_name, f"expected a sample time in seconds (a number > 0), "
                                      f"got {dt!r}")
    value = float(dt)
    if not (np.isfinite(value) and value > 0):
        raise ConfigError(field_name, f"sample time must be a finite number > 0, got {dt!r}")
    return value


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
        raise ConfigError(
            field_name, f"could not evaluate on symbolic (x, u): {err} (f is called with CasADi "
            "symbols: use casadi functions such as casadi.sin, not numpy's)"
        ) from err
    if out.shape != (nx, 1):
        raise ConfigError(
            field_name, f"must return {nx} values (one per state), returned shape {out.shape}"
        )
    return ca.Function("f", [x, u], [out], ["x", "u"], ["x_next"])


class Dynamics:
    """Base class: subclasses provide ``nx``, ``nu``, ``dt`` and :meth:`casadi_function`."""

    nx: int
    nu: int
    #: sample time in seconds (``None``: unknown; time axes count steps)
    dt: float | None = None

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
    """``x+ = A x + B u``.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix (a number for ``nx = 1``). A discrete-time python-control
        ``StateSpace`` is accepted here too (then leave ``B`` out); see
        :meth:`from_statespace` for continuous-time systems.
    B : array_like, shape (nx, nu)
        Input matrix (a flat array is one input).
    dt : float, optional
        Sample time in seconds (used for time axes; the model itself is in steps).

    Examples
    --------
    >>> LinearDynamics(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.1]], dt=0.1).nx
    2
    """

    A: np.ndarray
    #: ``None`` only while a StateSpace given as ``A`` is unpacked; always an array after
    B: np.ndarray = None  # type: ignore[assignment]
    dt: float | None = None
    nx: int = field(init=False)
    nu: int = field(init=False)
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if is_statespace(self.A):
            if self.B is not None:
                raise ConfigError("B", "give either a StateSpace as A (and no B) or the matrices "
                                       "A and B")
            sys = self.A
            if not _is_discrete(sys):
                raise ConfigError("A", "a continuous-time StateSpace needs a sample time and a "
                                       "discretisation: LinearDynamics.from_statespace(sys, "
                                       "dt=0.1, method='zoh')")
            object.__setattr__(self, "A", np.asarray(sys.A, dtype=float))
            object.__setattr__(self, "B", np.asarray(sys.B, dtype=float))
            if self.dt is None:
                object.__setattr__(self, "dt", _statespace_dt(sys))
        if self.B is None:
            raise ConfigError("B", "missing input matrix B (nx x nu)")
        A = check_finite("A", self.A)
        B = check_finite("B", self.B)
        if A.ndim == 0:
            A = A.reshape(1, 1)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ConfigError("A", f"expected a square matrix, got shape {A.shape}")
        if B.ndim == 0 and A.shape[0] == 1:
            B = B.reshape(1, 1)
        if B.ndim == 1:
            B = B.reshape(-1, 1)
        if B.ndim != 2 or B.shape[0] != A.shape[0]:
            raise ConfigError(
                "B", f"expected {A.shape[0]} rows (the size of A), got shape {B.shape}"
            )
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "dt", check_dt("dt", self.dt))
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

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``A x + B u``."""
        return self.A @ np.asarray(x, float).reshape(-1) + self.B @ np.asarray(u, float).reshape(-1)

    @classmethod
    def from_statespace(cls, sys: Any, dt: float | None = None,
                        method: str | None = None) -> LinearDynamics:
        """Linear dynamics from a python-control ``StateSpace``.

        Parameters
        ----------
        sys : control.StateSpace
            A discrete-time system (``control.ss(A, B, C, D, 0.1)``) is taken as
            it is; its sample time is kept. A continuous-time system
            (``control.ss(A, B, C, D)``) is discretised with ``dt`` and ``method``.
            ``C`` and ``D`` are not used (the controller reads the state).
        dt : float, optional
            Sample time in seconds: required for a continuous-time system; for a
            discrete-time one it must equal the system's own (or be omitted).
        method : str, optional
            Discretisation of a continuous-time system, one of
            :data:`DISCRETISATIONS` (``control.StateSpace.sample``); required
            with a continuous-time system (no silent default).

        Returns
        -------
        LinearDynamics
            With ``dt`` set (``None`` for a discrete-time system of unspecified
            sample time, ``dt=True`` in python-control).

        Raises
        ------
        ConfigError
            ``sys`` is not a state-space system, or ``dt``/``method`` are
            missing or inconsistent.
        """
        if not is_statespace(sys):
            raise ConfigError("sys", f"expected a control.StateSpace (control.ss(A, B, C, D, "
                                     f"dt)), got {type(sys).__name__}")
        if _is_discrete(sys):
            own = _statespace_dt(sys)
            if method is not None:
                raise ConfigError("method", "the system is already discrete-time; leave method "
                                            "out (it discretises continuous-time systems)")
            given = check_dt("dt", dt)
            if given is not None and own is not None and not np.isclose(given, own):
                raise ConfigError("dt", f"the system's sample time is {own}, got dt = {given}; "
                                        "resample it with sys.sample() first or leave dt out")
            return cls(np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float),
                       dt=own if own is not None else given)
        step = check_dt("dt", dt)
        if step is None:
            raise ConfigError("dt", "a continuous-time system needs a sample time: "
                                    "from_statespace(sys, dt=0.1, method='zoh')")
        if method is None:
            raise ConfigError("method", "a continuous-time system needs a discretisation method: "
                                        f"one of {', '.join(DISCRETISATIONS)} (e.g. 'zoh')")
        if method not in DISCRETISATIONS:
            raise ConfigError("method", f"expected one of {', '.join(DISCRETISATIONS)}, got "
                                        f"{method!r}")
        discrete = sys.sample(step, method=method)
        return cls(np.asarray(discrete.A, dtype=float), np.asarray(discrete.B, dtype=float),
                   dt=step)


def _is_discrete(sys: Any) -> bool:
    """python-control's convention: ``dt`` 0 continuous, ``True`` or a number > 0 discrete."""
    dt = sys.dt
    if dt is None:  # python-control: "unspecified", treated as continuous unless combined
        return False
    return dt is True or (not isinstance(dt, bool) and float(dt) > 0)


def _statespace_dt(sys: Any) -> float | None:
    return None if sys.dt is True else float(sys.dt)


@dataclass(frozen=True, eq=False)
class NonlinearDynamics(Dynamics):
    """Discrete-time ``x+ = f(x, u)`` from a CasADi function or a callable.

    Parameters
    ----------
    f : callable or casadi.Function
        ``f(x, u)`` returning the next state (``nx`` values); called once on
        CasADi symbols, so write it with CasADi operations (``casadi.sin``).
    nx, nu : int
        State and input sizes.
    dt : float, optional
        Sample time in seconds, for time axes.
    """

    f: Callable | ca.Function
    nx: int
    nu: int
    dt: float | None = None
    _fun: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_dims(self.nx, self.nu)
        object.__setattr__(self, "dt", check_dt("dt", self.dt))
        object.__setattr__(self, "_fun", _trace("f", self.f, self.nx, self.nu))

    def casadi_function(self) -> ca.Function:
        return self._fun


@dataclass(frozen=True, eq=False)
class ContinuousDynamics(Dynamics):
    """``dx/dt = f(x, u)`` with zero-order-hold input, discretised by RK4.

    Parameters
    ----------
    f : callable or casadi.Function
        Right-hand side ``f(x, u)`` (``nx`` values); called once on CasADi
        symbols, so write it with CasADi operations (``casadi.sin``).
    nx, nu : int
        State and input sizes.
    dt : float
        Sample time in seconds (the input is held over it).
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
        if self.dt is None:
            raise ConfigError("dt", "a continuous-time model needs its sample time dt > 0")
        object.__setattr__(self, "dt", check_dt("dt", self.dt))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or self.substeps < 1:
            raise ConfigError("substeps", f"expected an integer >= 1, got {self.substeps!r}")
        ode = _trace("f", self.f, self.nx, self.nu)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        h = float(self.dt) / self.substeps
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
    for label, value in (("nx", nx), ("nu", nu)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigError(label, f"expected an integer >= 1, got {value!r}")
