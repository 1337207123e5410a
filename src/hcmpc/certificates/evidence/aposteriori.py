"""A posteriori estimation of the Theorem 1 constants along a trajectory (Section VI-B).

Pointwise, at each closed-loop state ``x_j``:

* ``sigma1(x_j) = min_{n < N-Nt} (lambda_{N-Nt} / lambda_n)^(1/(N-Nt-n))``,
  ``C1(x_j) = max_{n <= N-Nt} lambda_n / (sigma1(x_j)^n lambda_0)``;
* ``sigma2(x_j)``: with ``C2 = 1``, the smallest value in ``[0, 1)`` with
  ``V_Nt(x_s) <= lambda_{N-Nt} sum_{i=1}^{Nt} sigma^i`` (bisection) and
  ``V_1(x_d^*(Nt-1|x_s)) <= lambda_{N-Nt} sigma^Nt`` (explicit);
* ``delta(x_j)`` from eq:VtildeVdiff1 directly.

The trajectory values are the worst case over the states. Pointwise
estimates whose denominator costs are below ``threshold`` are discarded. The
paper's rule has two readings: ``discard="term"`` (default) drops only the
small terms of the minimum defining ``sigma1``; ``discard="estimate"`` drops
a pointwise estimate when any of its denominators is small (for ``sigma1``:
any ``lambda_n``, ``n < N - Nt``). On the quadrotor the second reading skips
the states that bound alpha and yields an alpha_theorem1 above the direct RDP
alpha, so hcmpc defaults to the first (docs/reproduction.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hcmpc.certificates.evidence.decomposition import Decomposition
from hcmpc.certificates.formulas.closed_form import geometric


@dataclass(frozen=True)
class PointwiseConstants:
    sigma1: float | None
    C1: float | None
    sigma2: float | None
    delta: float | None
    sigma2_reason: str = ""


def sigma1_pointwise(lambdas: np.ndarray, N: int, Nt: int) -> float:
    """``sigma1(x_j)`` of Section VI-B (needs ``N - Nt >= 1``)."""
    m = N - Nt
    ref = lambdas[m]
    return float(min((ref / lambdas[n]) ** (1.0 / (m - n)) for n in range(m)))


def c1_pointwise(lambdas: np.ndarray, sigma1: float, N: int, Nt: int) -> float:
    m = N - Nt
    return float(max(lambdas[n] / (sigma1**n * lambdas[0]) for n in range(m + 1)))


def sigma2_pointwise(V_Nt: float, V_1_end: float, lam_bridge: float, Nt: int,
                     tol: float = 1e-12) -> tuple[float | None, str]:
    """Smallest ``sigma in [0, 1)`` meeting both tail inequalities with ``C2 = 1``."""
    if lam_bridge <= 0.0:
        return None, "lambda_{N-Ntilde} is zero"
    if V_Nt > lam_bridge * Nt * (1.0 - 1e-15):
        return None, (f"V_Ntilde(x_s) = {V_Nt:.6g} exceeds lambda_(N-Ntilde) * Ntilde = "
                      f"{lam_bridge * Nt:.6g}: no sigma2 < 1 with C2 = 1")
    lo, hi = 0.0, 1.0
    if V_Nt <= 0.0:
        hi = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if lam_bridge * geometric(mid, 1, Nt) >= V_Nt:
            hi = mid
        else:
            lo = mid
    explicit = (max(V_1_end, 0.0) / lam_bridge) ** (1.0 / Nt)
    if explicit >= 1.0:
        return None, "V_1(x_d^*(Ntilde-1|x_s)) >= lambda_(N-Ntilde): no sigma2 < 1 with C2 = 1"
    return max(hi, explicit), ""


def pointwise_constants(d: Decomposition, threshold: float, discard: str) -> tuple[
    PointwiseConstants, bool
]:
    """Constants at one state; the flag says whether every estimate there was discarded.

    Denominators: ``lambda_n`` (``n < N-Nt``) for ``sigma1``, ``lambda_0`` for
    ``C1``, ``lambda_{N-Nt}`` for ``sigma2`` and ``V_Nt(x_s)`` for ``delta``.
    ``discard="estimate"`` drops an estimate when any of its denominators is
    below ``threshold``; ``discard="term"`` drops only the small terms of the
    minimum defining ``sigma1``.
    """
    N, Nt = d.N, d.Ntilde
    m = N - Nt
    lam = d.lambdas
    sigma1 = C1 = sigma2 = delta = None
    reason = ""
    if m >= 1 and lam[0] >= threshold:
        small = [n for n in range(m) if lam[n] < threshold]
        keep = [n for n in range(m) if n not in small]
        if discard == "estimate" and small:
            keep = []
        if keep:
            sigma1 = float(min((lam[m] / lam[n]) ** (1.0 / (m - n)) for n in keep))
            if sigma1 > 0:
                C1 = c1_pointwise(lam, sigma1, N, Nt)
            else:
                sigma1 = None
    tails = d.tail_values()
    if tails is not None and lam[m] >= threshold and np.all(np.isfinite(tails)):
        sigma2, reason = sigma2_pointwise(float(tails[0]), float(tails[-1]), float(lam[m]), Nt)
    if d.tail_s is not None and d.uc_s is not None and d.uc_s.value >= threshold:
        delta = (d.tail_s.value - d.uc_s.value) / d.uc_s.value
    discarded = all(v is None for v in (sigma1, C1, sigma2, delta)) and not reason
    return PointwiseConstants(sigma1, C1, sigma2, delta, reason), discarded


@dataclass
class TrajectoryConstants:
    """Worst case of the pointwise constants over a trajectory."""

    sigma1: float | None = None
    C1: float | None = None
    sigma2: float | None = None
    C2: float = 1.0
    delta: float | None = None
    worst_state: dict[str, np.ndarray] = field(default_factory=dict)
    n_states: int = 0
    n_discarded: int = 0
    reasons: list[str] = field(default_factory=list)


def trajectory_constants(decompositions: list[Decomposition], threshold: float = 1e-5,
                         discard: str = "term") -> TrajectoryConstants:
    """``sigma1, C1, sigma2, delta`` (and ``C2 = 1``) as the worst case over the states."""
    if discard not in ("estimate", "term"):
        raise ValueError(f"discard must be 'estimate' or 'term', got {discard!r}")
    out = TrajectoryConstants()
    for d in decompositions:
        pc, dropped = pointwise_constants(d, threshold, discard)
        out.n_states += 1
        if dropped:
            out.n_discarded += 1
            continue
        if pc.sigma2_reason:
            out.reasons.append(f"x = {np.round(d.x, 4).tolist()}: {pc.sigma2_reason}")
        for name in ("sigma1", "C1", "sigma2", "delta"):
            value = getattr(pc, name)
            if value is None:
                continue
            current = getattr(out, name)
            if current is None or value > current:
                setattr(out, name, float(value))
                out.worst_state[name] = d.x
    if out.delta is not None:
        out.delta = max(out.delta, 0.0)  # smallest delta >= 0 satisfying eq:VtildeVdiff1
    return out
