"""Decay rates without guesswork: ``sigma = "auto"`` (Assumptions 3 and 4).

Every choice of decay rates gives valid constants ``C1..C4`` (the smallest or
largest satisfying eq:bctr, eq:bunctr, eq:lctr, eq:blctr over the examined
states), so the rates may be chosen after the sigma-free extremes are known.
With ``M_n = sup lambda_n / lambda_0``, ``R_n = inf lambda_n^+ / lambda_0^+``,
``m = N - Ntilde`` and the sigma-free ``c2``/``c4`` extremes:

* Theorem 1 (eq:thm_alpha) reads ``sigma1`` only through
  ``C1 sigma1^m = max_n M_n sigma1^(m-n)``, smallest (``= M_m``) for every
  ``sigma1 <= sigma1* = min_n (M_m / M_n)^(1/(m-n))``: ``sigma1 = sigma1*``, the
  largest such rate (it keeps ``C1`` and Proposition 5's horizon smallest);
* ``sigma2`` maximises eq:thm_alpha numerically (a grid and a bounded scalar
  refinement; ``C2`` depends on it through ``sum_j sigma2^j``);
* Theorem 2 (eq:thm2) reads ``sigma3`` through ``C3 sigma3^m = min_n R_n sigma3^(m-n)``,
  largest (``= R_m``) for every ``sigma3 >= sigma3* = max_n (R_m/R_n)^(1/(m-n))``, and
  ``sigma4`` through ``C4 sigma4^Nt = min_n c4_n sigma4^(Nt-1-n)``, largest for
  ``sigma4 >= sigma4*``; the smallest such rates are taken.

A rate that would have to reach 1 is taken as ``1 - 1e-6`` (the rates lie in (0, 1)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.formulas.closed_form import geometric

#: the largest decay rate used where the best one is the limit 1
RATE_MAX = 1.0 - 1e-6


@dataclass(frozen=True)
class DecayChoice:
    """The chosen ``(sigma1, sigma2, sigma3, sigma4)`` and why."""

    sigma: tuple[float, float, float, float]
    reason: str


def _clip(rate: float) -> float:
    return float(min(max(rate, 1e-6), RATE_MAX))


def _flat_upper(values: list[float]) -> float:
    """``min_n (v_m / v_n)^(1/(m-n))`` over ``n < m`` (``v_m`` is the last value); 1 if none."""
    m = len(values) - 1
    rates = [(values[m] / values[n]) ** (1.0 / (m - n)) for n in range(m) if values[n] > 0]
    return min(rates) if rates else 1.0


def _flat_lower(values: list[float]) -> float:
    """``max_n (v_m / v_n)^(1/(m-n))`` over ``n < m``; 0 if none."""
    m = len(values) - 1
    rates = [(values[m] / values[n]) ** (1.0 / (m - n)) for n in range(m) if values[n] > 0]
    return max(rates) if rates else 0.0


def choose(extremes: dict[str, float], N: int, Ntilde: int, delta: float) -> DecayChoice:
    """Decay rates maximising Theorem 1's alpha and Theorem 2's omega for these extremes.

    ``extremes`` maps ``c1[n]``, ``c2[n]`` to their (safe) sups and ``c3[n]``, ``c4[n]``
    to their infs, as :func:`hcmpc.certificates.formulas.closed_form.sigma_constants` reads them.
    """
    from scipy.optimize import minimize_scalar
    m, Nt = N - Ntilde, Ntilde
    M = [extremes[f"c1[{n}]"] for n in range(m + 1)]
    R = [extremes[f"c3[{n}]"] for n in range(m + 1)]
    c2 = [extremes[f"c2[{n}]"] for n in range(Nt)]
    c4 = [extremes[f"c4[{n}]"] for n in range(Nt)]
    s1 = _clip(_flat_upper(M))

    def loss(s2: float) -> float:  # C2 sigma2 (delta sum_{i<Nt} sigma2^i + sigma2^(Nt-1))
        C2 = max(c2[n] / geometric(s2, n + 1, Nt) for n in range(Nt))
        return C2 * s2 * (delta * geometric(s2, 0, Nt - 1) + s2 ** (Nt - 1))

    grid = np.linspace(1e-3, RATE_MAX, 400)
    best = float(grid[int(np.argmin([loss(s) for s in grid]))])
    step = grid[1] - grid[0]
    res = minimize_scalar(loss, bounds=(max(1e-6, best - step), min(RATE_MAX, best + step)),
                          method="bounded", options={"xatol": 1e-10})
    s2 = _clip(float(res.x) if res.success and loss(res.x) <= loss(best) else best)
    s3 = _clip(_flat_lower(R))
    s4 = _clip(_flat_lower(c4))
    reason = (f"sigma1 = {s1:.6g}: the largest rate with C1 sigma1^(N-Ntilde) minimal; sigma2 = "
              f"{s2:.6g} maximises Theorem 1's alpha; sigma3 = {s3:.6g}, sigma4 = {s4:.6g}: the "
              "smallest rates with Theorem 2's omega maximal")
    return DecayChoice((s1, s2, s3, s4), reason)
