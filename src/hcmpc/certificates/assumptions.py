"""The assumptions certificates rest on, checked where the certificate is made.

* converged solves: approximate (real-time iteration) backends are refused;
* Assumption 2 (``X1`` control invariant under ``U``): decided exactly for
  linear dynamics and polyhedral ``X1`` (:func:`hcmpc.checks.check_control_invariance`);
  when it fails, every a priori certificate is not certified, naming the
  witness state;
* failed auxiliary solves make the certificates that read them unavailable
  (:func:`hcmpc.certificates.theorems.side`);
* a simulated closed-loop cost outside the certified bounds is an
  error-level finding (``hcmpc certify`` exits 1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hcmpc.certificates.report import Certificate, Finding
from hcmpc.checks import InvarianceCheck, check_control_invariance
from hcmpc.controller import HCMPC, solver_key
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.solvers.registry import backends_with, capabilities

#: relative tolerance of the closed-loop bound check
BOUND_TOL = 1e-7


def refuse_approximate(mpc: HCMPC, auxiliary: bool = True) -> None:
    """Certificates take differences of converged value functions: refuse approximate solvers.

    Decided from the backends' declared capabilities
    (:func:`~hcmpc.solvers.base.capabilities`, nothing is imported), so a main solver the
    certificate never calls is not built for the check.
    """
    names = [("backend", mpc.backend, mpc.N, mpc.Ntilde)]
    if auxiliary:
        names.append(("aux_backend", mpc.aux_backend, mpc.Ntilde, mpc.Ntilde))
    for label, name, N, Ntilde in names:
        built = mpc.cache.peek(solver_key(name, "hc", N, Ntilde))  # given or built before
        if not capabilities(name).converged or getattr(built, "is_approximate", False):
            qp = ", ".join(backends_with(converged=True, linear_only=True))
            nlp = ", ".join(backends_with(converged=True, linear_only=False))
            raise ConfigError(label, f"certificates take differences of converged value "
                              f"functions; backend {name!r} returns approximate "
                              f"iterates. Use a converged backend ({qp} for QPs; {nlp} for "
                              "NLPs)")


def invariance(problem: HCMPCProblem) -> InvarianceCheck:
    """Assumption 2 for the a priori certificates."""
    return check_control_invariance(problem)


def apply(certs: dict[str, Certificate], checks: dict[str, Any]) -> dict[str, Certificate]:
    """Un-certify every certificate whose assumption check failed."""
    check = checks.get("invariance")
    if check is None or check.invariant is not False:
        return certs
    where = "" if check.witness is None else f" (witness x = {np.round(check.witness, 12).tolist()})"
    reason = f"X1 is not control invariant under U (Assumption 2): {check.reason}{where}"
    return {name: c.uncertified(reason) for name, c in certs.items()}


def bound_findings(bounds: dict[str, Any]) -> list[Finding]:
    """``lower <= J <= upper`` for a simulated closed-loop cost ``J`` (certified bounds only)."""
    J = bounds.get("closed_loop_cost")
    if J is None or not np.isfinite(J):
        return []
    out = []
    upper, lower = bounds.get("upper"), bounds.get("lower")
    scale = BOUND_TOL * (1.0 + abs(J))
    if upper is not None and J > upper + scale:
        which = ", ".join(f"{k} = {v:.10g}" for k, v in bounds.get("upper_by", {}).items()
                          if J > v + scale)
        out.append(Finding("error", f"the simulated closed-loop cost J = {J:.10g} exceeds the "
                           f"certified upper bound ({which}): a certificate is wrong"))
    truncated = bool(bounds.get("closed_loop_truncated"))
    if lower is not None and not truncated and J < lower - scale:
        which = ", ".join(f"{k} = {v:.10g}" for k, v in bounds.get("lower_by", {}).items()
                          if J < v - scale)
        out.append(Finding("error", f"the simulated closed-loop cost J = {J:.10g} is below the "
                           f"certified lower bound ({which}): a certificate is wrong"))
    return out
