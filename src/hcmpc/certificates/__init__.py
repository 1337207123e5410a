"""Closed-loop performance certificates of the paper (Sections III-VI).

The entry point is :func:`certify` with one :class:`CertifyOptions`. The
pieces are importable for custom studies: the pointwise ratios and the nodes
they read (:mod:`~hcmpc.certificates.ratios`), the evidence strategies
(:func:`~hcmpc.certificates.exact1d.exact_1d`,
:func:`~hcmpc.certificates.global_.global_extremes`,
:func:`~hcmpc.certificates.estimate.estimate_extremes`,
:func:`~hcmpc.certificates.evidence.over_points`), the paper's results as
functions of the extremes (:mod:`~hcmpc.certificates.theorems`) and the
closed-form formulas (:mod:`~hcmpc.certificates.formulas`).
"""

from hcmpc.certificates.certify import CERTIFICATE_NAMES, certify, choose_method
from hcmpc.certificates.decomposition import Decomposition, decompose
from hcmpc.certificates.evidence import Evidence, Extreme, Side
from hcmpc.certificates.formulas import (
    lcss_alpha,
    lower_bound,
    reduced_alpha,
    stabilizing_horizon,
    theorem1_alpha,
    theorem2_omega,
    upper_bound,
)
from hcmpc.settings.certify import CertifyOptions
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.certificates.ratios import Ratio, ratio_set
from hcmpc.certificates.report import Certificate, CertificationReport, Finding, NotApplicable

__all__ = [
    "CERTIFICATE_NAMES",
    "Certificate",
    "CertificationReport",
    "CertifyOptions",
    "Decomposition",
    "Evidence",
    "ExecutionOptions",
    "Extreme",
    "Finding",
    "NotApplicable",
    "Ratio",
    "Side",
    "certify",
    "choose_method",
    "decompose",
    "lcss_alpha",
    "lower_bound",
    "ratio_set",
    "reduced_alpha",
    "stabilizing_horizon",
    "theorem1_alpha",
    "theorem2_omega",
    "upper_bound",
]
