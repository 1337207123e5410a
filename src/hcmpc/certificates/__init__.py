"""Closed-loop performance certificates of the paper (Sections III-VI).

The entry point is :func:`certify`; the building blocks (pointwise
decomposition, ratio extrema, closed-form formulas, Proposition 4, the a
posteriori estimators) are importable for custom studies.
"""

from hcmpc.certificates.certify import CertificationReport, certify
from hcmpc.certificates.decomposition import PointwiseDecomposition, decompose
from hcmpc.certificates.formulas import (
    lcss_alpha,
    lower_bound,
    reduced_alpha,
    stabilizing_horizon,
    theorem1_alpha,
    theorem2_omega,
    upper_bound,
)
from hcmpc.certificates.result import Certificate

__all__ = [
    "Certificate",
    "CertificationReport",
    "PointwiseDecomposition",
    "certify",
    "decompose",
    "lcss_alpha",
    "lower_bound",
    "reduced_alpha",
    "stabilizing_horizon",
    "theorem1_alpha",
    "theorem2_omega",
    "upper_bound",
]
