"""Settings read from a configuration next to the problem: simulation and solver.

The ``[certify]`` table is :class:`hcmpc.certificates.options.CertifyOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class SimulationSettings:
    """The ``[simulation]`` table.

    Attributes
    ----------
    x0 : ndarray or None
        Initial state; ``None`` when neither the file nor a built-in model gives one.
    steps : int
        Number of closed-loop steps (default 200).
    tol : float
        ``J`` is summed until ``||x_k|| <= tol`` (default 1e-6).
    warm_start : bool
        Start each solve from the shifted previous solution (default true).
    """

    x0: np.ndarray | None = None
    steps: int = 200
    tol: float = 1e-6
    warm_start: bool = True


@dataclass(frozen=True)
class SolverSettings:
    """The ``[solver]`` table.

    Attributes
    ----------
    backend : str or None
        Registered backend name; ``None`` picks ``daqp`` for linear-quadratic
        problems and ``ipopt`` otherwise.
    aux_backend : str or None
        Backend of the auxiliary problems certificates solve (default:
        :func:`hcmpc.controller.auto_aux_backend`: ``sqp`` for nonlinear problems
        where it can be built, else ``backend``;
        :data:`hcmpc.solvers.registry.AUX_BACKEND_DEFAULT`).
    options : dict
        ``[solver.options]``, passed unchanged to the backend, which rejects
        settings it does not know.
    """

    backend: str | None = None
    aux_backend: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
