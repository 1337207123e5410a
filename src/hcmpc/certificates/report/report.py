"""Certificates and the certification report.

A certificate is never clipped into its admissible range: a value outside it
is reported as not certified, with the reason. Its ``status`` says what it
rests on:

``certified``
    admissible, and its value follows from an exhaustive or globally optimal
    computation over ``X1`` (``method`` exact/global) or from the closed loop
    it was evaluated along (``method`` trajectory, valid for that ``x0``);
``estimate``
    computed from samples: in range, but not a guarantee (``statement`` gives
    its probabilistic meaning);
``not certified``
    computed, but outside the admissible range, unproven, or resting on a
    broken assumption (``reason``);
``not applicable``
    the result does not apply here (``reason``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hcmpc._json import json_float as _json_float
from hcmpc.certificates.evidence.evidence import Evidence
from hcmpc.certificates.report import render
from hcmpc.closed_loop import ClosedLoopResult

#: alpha at or below this is zero within round-off: no closed-loop bound
ALPHA_TOL = 1e-9
#: omega / alpha round-off allowance at the other ends of their ranges
RANGE_TOL = 1e-12

CERTIFIED, ESTIMATE, NOT_CERTIFIED, NOT_APPLICABLE = (
    "certified", "estimate", "not certified", "not applicable")


@dataclass(frozen=True)
class Certificate:
    """One certified (or not) quantity.

    Attributes
    ----------
    name : str
        ``alpha_rdp``, ``omega_theorem2``, ...
    value : float or None
        The safe side: a proven bound for exact/global evidence (for an alpha,
        never above the true one), the value along the trajectory, or the
        extreme seen for an estimate. ``None`` when it does not apply.
    status : str
        ``certified``, ``estimate``, ``not certified`` or ``not applicable``.
    reason : str
        Why it is not certified or does not apply (empty when certified).
    witness_value : float or None
        The other side, attained at ``witness_state`` (for an alpha: the true
        alpha is at most this).
    witness_state : ndarray or None
    gap : float or None
        ``|value - witness_value|``.
    constants : dict
        Constants the value was computed from (``C1``, ``sigma1``, ``delta``...).
    method : str
        ``exact``, ``global``, ``trajectory`` or ``estimate``.
    n_states, n_discarded : int
        States (cells for the global method) examined; pointwise states skipped
        because a denominator was below the threshold.
    equation : str
        The paper's ``\\label`` of the formula.
    statement : str
        For estimates: the probabilistic statement.
    caveat : str
        For a certified value that bounds nothing yet: why (an omega without a
        certified alpha, Lemma 2).
    """

    name: str
    value: float | None
    status: str
    reason: str = ""
    witness_value: float | None = None
    witness_state: np.ndarray | None = None
    gap: float | None = None
    constants: dict[str, float] = field(default_factory=dict)
    method: str = ""
    n_states: int = 0
    n_discarded: int = 0
    equation: str = ""
    statement: str = ""
    caveat: str = ""

    @property
    def admissible(self) -> bool:
        """True only for a certified value (never for an estimate)."""
        return self.status == CERTIFIED

    @property
    def estimate(self) -> bool:
        return self.method == "estimate"

    @property
    def worst_state(self) -> np.ndarray | None:
        """The state attaining the extremum (the witness)."""
        return self.witness_state

    def uncertified(self, reason: str) -> Certificate:
        """This certificate with a broken assumption: not certified, ``reason`` first.

        Also when it was not applicable anyway: the broken assumption is the
        first thing to fix (docs/certificates.md, *Assumptions*).
        """
        full = f"{reason}; {self.reason}" if self.reason else reason
        return replace(self, status=NOT_CERTIFIED, reason=full, caveat="")

    def to_dict(self) -> dict[str, Any]:
        state = self.witness_state
        return {
            "value": _json_float(self.value),
            "admissible": self.admissible,
            "status": self.status,
            "estimate": self.estimate,
            "reason": self.reason or None,
            "witness_value": _json_float(self.witness_value),
            "witness_state": None if state is None else np.asarray(state).tolist(),
            "worst_state": None if state is None else np.asarray(state).tolist(),
            "gap": _json_float(self.gap),
            "method": self.method,
            "n_states": self.n_states,
            "n_discarded": self.n_discarded,
            "equation": self.equation,
            "statement": self.statement or None,
            "caveat": self.caveat or None,
            "constants": {k: _json_float(v) for k, v in self.constants.items()},
        }


def not_applicable(name: str, reason: str, equation: str = "", method: str = "") -> Certificate:
    """A certificate that could not be computed, with the reason."""
    return Certificate(name, None, NOT_APPLICABLE, reason, method=method, equation=equation)


def _status(method: str, in_range: bool, proven: bool, reason: str) -> tuple[str, str]:
    if not in_range:
        return NOT_CERTIFIED, reason
    if method == "estimate":
        return ESTIMATE, ""
    if not proven:
        return NOT_CERTIFIED, "the bound is not proven (see the evidence's reason)"
    return CERTIFIED, ""


def alpha_certificate(name: str, value: float, *, method: str, proven: bool = True,
                      resolution: float = ALPHA_TOL, **kwargs: Any) -> Certificate:
    """Upper-bound coefficient: certified when ``alpha in (0, 1]`` (Lemma 1, eq:alpha).

    ``alpha = 0`` satisfies eq:dyn_prog but gives no closed-loop bound, so an
    alpha at or below ``resolution`` (zero within the accuracy of the evidence:
    round-off, or the global method's proof tolerance) is not certified.
    """
    if not math.isfinite(value):
        return Certificate(name, None, NOT_CERTIFIED, "value is not finite", method=method,
                           **kwargs)
    reason = ""
    if abs(value) <= resolution:
        reason = (f"alpha = {value:.6g} is not > 0 (zero within {resolution:g}, the accuracy of "
                  "its evidence): no closed-loop bound (needs alpha in (0, 1])")
    elif value < 0.0:  # clearly negative: no accuracy to mention
        reason = f"alpha = {value:.6g} < 0: no closed-loop bound (needs alpha in (0, 1])"
    elif value > 1.0 + RANGE_TOL:
        reason = f"alpha = {value:.6g} > 1 (needs alpha in (0, 1])"
    status, reason = _status(method, not reason, proven, reason)
    return Certificate(name, value, status, reason, method=method, **kwargs)


def omega_certificate(name: str, value: float, *, method: str, proven: bool = True,
                      **kwargs: Any) -> Certificate:
    """Lower-bound coefficient: certified when ``omega in [0, 1)`` (Proposition 2)."""
    if not math.isfinite(value):
        return Certificate(name, None, NOT_CERTIFIED, "value is not finite", method=method,
                           **kwargs)
    reason = ""
    witness = kwargs.get("witness_value")
    if value < -RANGE_TOL and witness is not None and witness >= -RANGE_TOL:
        reason = (f"omega's proven lower bound {value:.3g} is below 0 while the worst state "
                  f"found attains {witness:.3g} (gap {witness - value:.3g}): omega = 0 is not "
                  "proven, and it would add nothing over the lower bound V")
    elif value < -RANGE_TOL:
        reason = f"omega = {value:.6g} < 0 (needs omega in [0, 1))"
    elif value >= 1.0:
        reason = f"omega = {value:.6g} >= 1 (needs omega in [0, 1))"
    status, reason = _status(method, not reason, proven, reason)
    return Certificate(name, value, status, reason, method=method, **kwargs)


@dataclass(frozen=True)
class Finding:
    """A check made on the report itself (``level`` ``"error"`` makes ``hcmpc certify`` exit 1)."""

    level: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return {"level": self.level, "message": self.message}


@dataclass
class CertificationReport:
    """Every certificate, constant and bound for one ``(N, Ntilde)``.

    ``bounds`` holds ``V(x0)`` and the bounds at ``x0``: ``upper``/``lower`` from
    certified certificates only (``upper_by``/``lower_by`` per certificate),
    ``upper_estimate``/``lower_estimate`` from estimates, and the simulated
    closed-loop cost ``closed_loop_cost``. ``assumptions`` holds one
    :class:`~hcmpc.certificates.report.assumptions.AssumptionCheck` per assumption.

    ``print(report)`` prints :meth:`summary`; in a notebook the report is
    shown as a table (:meth:`_repr_html_`).
    """

    N: int
    Ntilde: int
    mode: str
    method: str
    certificates: dict[str, Certificate]
    constants: dict[str, float | None]
    bounds: dict[str, Any]
    n_states: int
    x0: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    assumptions: dict[str, Any] = field(default_factory=dict)
    evidence_details: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    elapsed: float = 0.0
    #: the closed loop a posteriori certificates were read from (None a priori)
    closed_loop: ClosedLoopResult | None = field(default=None, repr=False)
    #: pointwise decompositions along that closed loop
    decompositions: list = field(default_factory=list, repr=False)
    evidence: Evidence | None = field(default=None, repr=False)
    #: what solved: ``backend`` (the closed loop's), ``aux_backend``, ``backend_requested``
    #: (the controller's, when certification ran on another) and ``solved_by`` (every backend
    #: whose solvers were used, fallbacks included)
    backends: dict[str, Any] = field(default_factory=dict)
    #: which coordinates the certificates are in (:func:`hcmpc.tracking.coordinates_dict`:
    #: the model's own, shifted about a setpoint, augmented with the previous input)
    coordinates: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> Certificate:
        return self.certificates[name]

    def summary(self, verbose: bool = False) -> str:
        """The readable multi-line summary (:func:`hcmpc.certificates.report.render.text`).

        Parameters
        ----------
        verbose : bool
            Keep solver internals (status codes, KKT residuals) in the reasons.
        """
        return render.text(self.to_dict(), verbose=verbose)

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        """Notebook display: a table of certificate, status, value, method and bound."""
        return render.html_table(self.to_dict())

    @property
    def ok(self) -> bool:
        """No error-level finding (e.g. a simulated cost outside the certified bounds)."""
        return not any(f.level == "error" for f in self.findings)

    def to_dict(self) -> dict[str, Any]:
        return {
            "N": self.N,
            "Ntilde": self.Ntilde,
            "mode": self.mode,
            "method": self.method,
            **self.backends,
            "n_states": self.n_states,
            "x0": None if self.x0 is None else np.asarray(self.x0).tolist(),
            "coordinates": self.coordinates,
            "certificates": {k: v.to_dict() for k, v in self.certificates.items()},
            "constants": {k: _json_float(v) for k, v in self.constants.items()},
            "bounds": {k: (v if isinstance(v, (bool, dict, str)) else _json_float(v))
                       for k, v in self.bounds.items()},
            "assumptions": {k: v.to_dict() for k, v in self.assumptions.items()},
            "evidence": self.evidence_details,
            "findings": [f.to_dict() for f in self.findings],
            "notes": self.notes,
            "options": self.options,
            "closed_loop": None if self.closed_loop is None else _closed_loop_summary(
                self.closed_loop),
            "elapsed_s": self.elapsed,
        }


def _closed_loop_summary(run: ClosedLoopResult) -> dict[str, Any]:
    """How the closed loop a certificate was evaluated along ended, with the solvers' own
    statuses (``raw_status_counts``: e.g. IPOPT's ``Solve_Succeeded`` per step)."""
    return {"status": run.status, "steps": run.steps, "truncated": run.truncated,
            "raw_status": run.raw_status, "raw_status_counts": dict(run.raw_status_counts)}
