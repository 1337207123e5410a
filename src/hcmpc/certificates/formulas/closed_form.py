"""Closed-form certificates and bounds of the paper.

Pure functions of the constants; each cites the equation it implements.
Geometric sums are evaluated as sums, so ``sigma -> 1`` needs no special case.
"""

from __future__ import annotations

import math

import numpy as np


def geometric(sigma: float, start: int, stop: int) -> float:
    """``sum_{i=start}^{stop} sigma^i`` (0 when ``stop < start``)."""
    return float(sum(sigma**i for i in range(start, stop + 1)))


def theorem1_alpha(C1: float, C2: float, sigma1: float, sigma2: float, delta: float, N: int,
                   Ntilde: int) -> float:
    """Theorem 1, eq:thm_alpha.

    .. math:: \\alpha = 1 - C_1 C_2 \\sigma_1^{N-\\tilde N} \\sigma_2
        \\Big(\\delta \\frac{1-\\sigma_2^{\\tilde N}}{1-\\sigma_2} + \\sigma_2^{\\tilde N-1}\\Big)
    """
    return 1.0 - C1 * C2 * sigma1 ** (N - Ntilde) * sigma2 * (
        delta * geometric(sigma2, 0, Ntilde - 1) + sigma2 ** (Ntilde - 1)
    )


def reduced_alpha(C1: float, C2: float, sigma1: float, sigma2: float, N: int, Ntilde: int) -> float:
    """eq:alp_red, valid when ``V_Ntilde(x_s)`` already keeps ``x_d^*(1|x_s)`` in X1."""
    return 1.0 - C1 * C2 * sigma1 ** (N - Ntilde) * sigma2**Ntilde


def theorem2_omega(C3: float, C4: float, kappa: float, sigma3: float, sigma4: float, N: int,
                   Ntilde: int) -> float:
    """Theorem 2, eq:thm2: ``omega = C3 C4 kappa sigma3^(N-Ntilde) sigma4^Ntilde``."""
    return C3 * C4 * kappa * sigma3 ** (N - Ntilde) * sigma4**Ntilde


def upper_bound(C1: float, C2: float, sigma1: float, sigma2: float, N: int, Ntilde: int,
                max_stage_cost: float, alpha: float) -> float:
    """Proposition 3, eq:cl_ub: upper bound of ``J_inf`` from ``max_u l(x_k, u)``."""
    factor = geometric(sigma1, 0, N - Ntilde) + C2 * sigma1 ** (N - Ntilde) * sigma2 * geometric(
        sigma2, 0, Ntilde - 2
    )
    return C1 * factor * max_stage_cost / alpha


def lower_bound(C3: float, C4: float, sigma3: float, sigma4: float, kappa: float, N: int,
                Ntilde: int, min_stage_cost: float, omega: float) -> float:
    """Proposition 6, eq:cl_lb: lower bound of ``J_inf`` from ``min_u l(x_k, u)``."""
    factor = geometric(sigma3, 0, N - Ntilde - 1) + C4 * sigma3 ** (N - Ntilde) * sigma4 * geometric(
        sigma4, 0, Ntilde - 1
    )
    return C3 * kappa * factor * min_stage_cost / (1.0 - omega)


def stabilizing_horizon(C1: float, C2: float, sigma1: float, sigma2: float, delta: float) -> int:
    """Proposition 5, eq:stabhoriz: smallest ``N - Ntilde + 1`` guaranteeing ``alpha >= 0``.

    Returns 0 when ``sigma = max(sigma1, sigma2) = 0`` (then ``alpha = 1``).
    """
    sigma = max(sigma1, sigma2)
    if sigma == 0.0:
        return 0
    if not 0.0 < sigma < 1.0:
        raise ValueError(f"sigma = max(sigma1, sigma2) must lie in [0, 1), got {sigma}")
    # in logarithms: C1 C2 overflows for tiny sigma (1e-30 at N = 12), its logarithm does not
    # (and delta / (1 - sigma2) overflows for a holdability c = 1e308: log(delta + 1 - s2) does not)
    numerator = math.log(C1) + math.log(C2) + math.log(delta + 1.0 - sigma2) \
        - math.log(1.0 - sigma2)
    if not math.isfinite(numerator):
        raise ValueError(f"eq:stabhoriz is not finite for C1 = {C1!r}, C2 = {C2!r}, "
                         f"delta = {delta!r}")
    return max(0, math.ceil(numerator / math.log(1.0 / sigma)))


def lcss_alpha(beta: float, N: int, Ntilde_lcss: int) -> float:
    """eq:alpha_LCSS of the earlier constraint-horizon paper, in its own ``(N, Ntilde)``.

    Our HC pair ``(N, Ntilde)`` corresponds to its ``(N, Ntilde - 1)`` in
    set-enforcement terms.
    """
    return 1.0 - beta ** (N - Ntilde_lcss + 1) / (beta + 1.0) ** (N - Ntilde_lcss - 1)


def holdability_quadratic_delta(c: float, Q: np.ndarray, max_input_cost: float,
                                epsilon: float) -> float:
    """Quadratic specialisation of Proposition 4 (``z_s = x_s``, ``0 in U``).

    ``delta = max{c - 1, 1 + 2 max_u u'Ru / (lambda_min(Q) epsilon^2)}``.
    """
    lam_min = float(np.min(np.linalg.eigvalsh(np.atleast_2d(Q))))
    return max(c - 1.0, 1.0 + 2.0 * max_input_cost / (lam_min * epsilon**2))


def sigma_constants(extremes: dict[str, float], N: int, Ntilde: int,
                    sigmas: tuple[float, float, float, float]) -> dict[str, float]:
    """``C1..C4`` of Section VI-A from the sigma-free ratio extremes.

    ``extremes`` maps ``c1[n]``/``c2[n]`` to the sup and ``c3[n]``/``c4[n]``
    to the inf over the examined states of the corresponding ratio in
    :mod:`hcmpc.certificates.evidence.decomposition`.
    """
    s1, s2, s3, s4 = sigmas
    out: dict[str, float] = {}
    out["C1"] = max(_over(extremes[f"c1[{n}]"], s1**n, 0, s1) for n in range(N - Ntilde + 1))
    out["C2"] = max(
        _over(extremes[f"c2[{n}]"], geometric(s2, n + 1, Ntilde), 1, s2) for n in range(Ntilde)
    )
    out["C3"] = min(_over(extremes[f"c3[{n}]"], s3**n, 2, s3) for n in range(N - Ntilde + 1))
    out["C4"] = min(_over(extremes[f"c4[{n}]"], s4 ** (n + 1), 3, s4) for n in range(Ntilde))
    return out


def _over(value: float, power: float, index: int, rate: float) -> float:
    """``value / power`` of a decay-rate power; a power that underflows is a ConfigError.

    A rate such as ``1e-300`` makes ``sigma^n`` underflow to 0 (or the
    quotient overflow) in double precision: the constants would be
    infinite and Theorems 1-2 NaN.
    """
    quotient = value / power if power > 0.0 else math.inf
    if value != 0.0 and not math.isfinite(quotient):
        from hcmpc.exceptions import ConfigError

        raise ConfigError(f"sigma[{index}]", f"decay rate {rate:g} is too small: its powers "
                                             "underflow in double precision (the constants "
                                             "C1-C4 would be infinite); choose a larger rate")
    return quotient
