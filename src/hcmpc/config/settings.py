"""Settings read from a configuration next to the problem: simulation, solver, certificates."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: certificate modes understood by ``hcmpc certify``
CERTIFY_MODES = ("a-priori", "a-posteriori")
#: ways to obtain delta of eq:VtildeVdiff1
DELTA_METHODS = ("direct", "holdability")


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
        Backend of the auxiliary problems certificates solve (default: ``backend``).
    options : dict
        ``[solver.options]``, passed unchanged to the backend, which rejects
        settings it does not know.
    """

    backend: str | None = None
    aux_backend: str | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CertifySettings:
    """The ``[certify]`` table (read by ``hcmpc certify`` and ``hcmpc sweep``).

    Attributes
    ----------
    mode : str
        ``"a-priori"`` (uniform over X1) or ``"a-posteriori"`` (along the closed loop).
    sigma : tuple of 4 floats or None
        Decay rates ``(sigma1, sigma2, sigma3, sigma4)``, each in (0, 1); ``None``
        lets the certificate estimate them.
    delta : str
        ``"direct"`` (evaluate eq:VtildeVdiff1) or ``"holdability"`` (eq:deltaeq).
    holdability_c : float or None
        The constant ``c >= 1`` of the holdability bound (eq:eps).
    epsilon : float or None
        The radius ``epsilon > 0`` of eq:eps.
    threshold : float
        Ratios whose denominator is below it are skipped (default 1e-5).
    steps : int or None
        Closed-loop steps of the a posteriori certificate (default: ``simulation.steps``).
    """

    mode: str = "a-priori"
    sigma: tuple[float, float, float, float] | None = None
    delta: str = "direct"
    holdability_c: float | None = None
    epsilon: float | None = None
    threshold: float = 1e-5
    steps: int | None = None
