"""Certificate result objects.

A certificate is never clipped into its admissible range: a value outside it
is reported as not admissible, with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Certificate:
    """One certified (or not) quantity.

    Attributes
    ----------
    name : str
        ``alpha_rdp``, ``omega_theorem2``, ...
    value : float or None
        The computed value; ``None`` when the certificate does not apply.
    admissible : bool
        ``alpha in (0, 1]`` / ``omega in [0, 1)`` (or the quantity's own range).
    reason : str
        Why it is not admissible or does not apply (empty when admissible).
    worst_state : ndarray or None
        The state attaining the extremum.
    constants : dict
        Constants the value was computed from (``C1``, ``sigma1``, ``delta``...).
    method : str
        ``exact``, ``sampled`` or ``trajectory``.
    n_states : int
        States examined.
    n_discarded : int
        States skipped because a denominator was below the threshold.
    equation : str
        The paper's ``\\label`` of the formula.
    """

    name: str
    value: float | None
    admissible: bool
    reason: str = ""
    worst_state: np.ndarray | None = None
    constants: dict[str, float] = field(default_factory=dict)
    method: str = ""
    n_states: int = 0
    n_discarded: int = 0
    equation: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": _json_float(self.value),
            "admissible": self.admissible,
            "reason": self.reason or None,
            "worst_state": None if self.worst_state is None else np.asarray(self.worst_state).tolist(),
            "method": self.method,
            "n_states": self.n_states,
            "n_discarded": self.n_discarded,
            "equation": self.equation,
            "constants": {k: _json_float(v) for k, v in self.constants.items()},
        }


def _json_float(value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def not_applicable(name: str, reason: str, equation: str = "", method: str = "") -> Certificate:
    """A certificate that could not be computed, with the reason."""
    return Certificate(name, None, False, reason, method=method, equation=equation)


def alpha_certificate(name: str, value: float, **kwargs: Any) -> Certificate:
    """Upper-bound coefficient: admissible when ``alpha in (0, 1]`` (Lemma 1 / Proposition 1).

    ``alpha = 0`` satisfies eq:dyn_prog but gives no closed-loop bound, so it
    is reported as not admissible.
    """
    if not math.isfinite(value):
        return Certificate(name, None, False, "value is not finite", **kwargs)
    if value <= 0.0:
        reason = f"alpha = {value:.6g} <= 0: no closed-loop bound (needs alpha in (0, 1])"
        return Certificate(name, value, False, reason, **kwargs)
    if value > 1.0 + 1e-12:
        return Certificate(name, value, False, f"alpha = {value:.6g} > 1 (needs alpha in (0, 1])",
                           **kwargs)
    return Certificate(name, value, True, "", **kwargs)


def omega_certificate(name: str, value: float, **kwargs: Any) -> Certificate:
    """Lower-bound coefficient: admissible when ``omega in [0, 1)`` (Proposition 2)."""
    if not math.isfinite(value):
        return Certificate(name, None, False, "value is not finite", **kwargs)
    if value < -1e-12:
        return Certificate(name, value, False, f"omega = {value:.6g} < 0 (needs omega in [0, 1))",
                           **kwargs)
    if value >= 1.0:
        return Certificate(name, value, False, f"omega = {value:.6g} >= 1 (needs omega in [0, 1))",
                           **kwargs)
    return Certificate(name, value, True, "", **kwargs)
