"""Closed-loop performance certificates of the paper (Sections III-VI).

The entry point is :func:`certify` with one :class:`CertifyOptions`. The
pieces are importable for custom studies: the pointwise ratios and the nodes
they read (:mod:`~hcmpc.certificates.formulas.ratios`), the evidence strategies
(:func:`~hcmpc.certificates.evidence.exact1d.exact_1d`,
:func:`~hcmpc.certificates.evidence.global_.global_extremes`,
:func:`~hcmpc.certificates.evidence.estimate.estimate_extremes`,
:func:`~hcmpc.certificates.evidence.evidence.over_points`), the paper's results as
functions of the extremes (:mod:`~hcmpc.certificates.report.theorems`) and the
closed-form formulas (:mod:`~hcmpc.certificates.formulas.closed_form`).
"""

from hcmpc.certificates.certify import CERTIFICATE_NAMES, certify, choose_method
from hcmpc.certificates.evidence.decomposition import Decomposition, decompose
from hcmpc.certificates.evidence.evidence import Evidence, Extreme, Side
from hcmpc.certificates.formulas.closed_form import (
    lcss_alpha,
    lower_bound,
    reduced_alpha,
    stabilizing_horizon,
    theorem1_alpha,
    theorem2_omega,
    upper_bound,
)
from hcmpc.certificates.formulas.conditions import NotApplicable
from hcmpc.certificates.formulas.ratios import Ratio, ratio_set
from hcmpc.settings.certify import CertifyOptions
from hcmpc.certificates.report.report import Certificate, CertificationReport, Finding
from hcmpc.settings.execution import ExecutionOptions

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
