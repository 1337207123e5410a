"""The settings of one closed loop: horizons, simulation and solver.

The ``[horizon]``, ``[simulation]`` and ``[solver]`` tables of a configuration,
the flags of ``hcmpc simulate``/``certify``/``sweep``/``export`` and the Python
keywords, declared once (:mod:`hcmpc.fields`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.fields import Settings, setting
from hcmpc.backends import AUX_BACKEND_DEFAULT, BACKEND_DEFAULT, backends_with

#: commands that run a closed loop from a config
RUNS = ("simulate", "certify", "sweep", "export", "config")
#: commands that solve one configured pair (N, Ntilde)
ONE_PAIR = ("simulate", "certify", "export", "config")


def _state(name: str, value: Any) -> np.ndarray:
    return np.asarray(value, dtype=float)


@dataclass(frozen=True, kw_only=True)
class HorizonSettings(Settings):
    """The ``[horizon]`` table: the HC-MPC problem eq:VN_Ntilde.

    Attributes
    ----------
    N : int >= 2, optional
        Prediction horizon (``None``: the model's).
    Ntilde : int >= 2, optional
        Tail horizon, ``2 <= Ntilde <= N``: ``X1`` holds on ``x_1 .. x_{N-Ntilde+1}``,
        ``X2`` on the remaining ``Ntilde - 1`` predicted states.
    """

    TABLE = "horizon"

    N: int | None = setting(None, "prediction horizon N >= 2", kind="int", ge=2,
                            unset="from the model", flag="--N", commands=ONE_PAIR)
    Ntilde: int | None = setting(None, "tail horizon, 2 <= Ntilde <= N: X1 holds on "
                                 "x_1..x_{N-Ntilde+1}, X2 on the rest", kind="int", ge=2,
                                 unset="from the model", flag="--Ntilde", commands=ONE_PAIR)


@dataclass(frozen=True, kw_only=True)
class SimulationSettings(Settings):
    """The ``[simulation]`` table: the closed loop of ``hcmpc simulate`` (and ``J`` of certify).

    Attributes
    ----------
    x0 : ndarray, optional
        Initial state, one entry per state (``None``: the model's, if any).
    steps : int >= 1
        Most closed-loop steps.
    tol : float > 0
        ``J`` is summed until ``||x_k|| <= tol``.
    warm_start : bool
        Start each solve from the shifted previous solution.
    stop_at_convergence : bool
        Stop the closed loop once ``||x_k|| <= tol`` (``J`` is the same).
    """

    TABLE = "simulation"

    x0: np.ndarray | None = setting(None, "initial state, one number per state", kind="floats",
                                    unset="from the model", check=_state, metavar="a,b,...",
                                    commands=("simulate", "certify", "export", "config"))
    steps: int = setting(200, "most closed-loop steps", ge=1, commands=RUNS)
    tol: float = setting(1e-6, "J is summed until ||x_k|| <= tol; the run stops there", gt=0.0,
                         commands=())
    warm_start: bool = setting(True, "start each solve from the shifted previous solution",
                               commands=())
    stop_at_convergence: bool = setting(True, "stop the closed loop once ||x_k|| <= tol (J is "
                                        "the same); the flag runs every step", negate=True,
                                        unset="stop there",
                                        commands=("simulate", "sweep", "config"))


@dataclass(frozen=True, kw_only=True)
class SolverSettings(Settings):
    """The ``[solver]`` table: the backends of the closed loop and of the certificates.

    Attributes
    ----------
    backend : str, optional
        Registered backend name; ``None`` picks ``daqp`` for linear-quadratic
        problems and ``ipopt`` otherwise (:data:`hcmpc.backends.BACKEND_DEFAULT`).
    aux_backend : str, optional
        Backend of the auxiliary problems certificates solve
        (:data:`hcmpc.backends.AUX_BACKEND_DEFAULT`).
    options : dict
        ``[solver.options]``, checked by the backend (unknown options and
        options that are not plain data are refused, :mod:`hcmpc.solvers.options`).
    """

    TABLE = "solver"

    backend: str | None = setting(None, f"solver backend: {', '.join(backends_with())}",
                                  kind="str", unset=BACKEND_DEFAULT, commands=RUNS)
    aux_backend: str | None = setting(None, "backend of the auxiliary problems of the "
                                      "certificates (V_M, the tail, other horizons)", kind="str",
                                      unset=AUX_BACKEND_DEFAULT,
                                      commands=("certify", "sweep", "export", "config"))
    options: dict[str, Any] = setting(help="[solver.options]: flat table passed to the backend, "
                                      "which rejects settings it does not know", kind="table",
                                      default_factory=dict, commands=())
