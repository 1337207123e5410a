"""The global method proves only what the report reads (issue 31 item 1).

Without ``sigma`` the ratios only Theorems 1-2 read (``delta``, ``kappa``, ``c1..c4``) are
not bounded, and the baseline (eq:alpha_LCSS) only when asked; the report says what was
skipped and names the flag that asks for it. The certificates it does compute are the
same as when everything is computed.
"""

from __future__ import annotations

import pytest
from independent import Case, build_problem

from hcmpc import HCMPC
from hcmpc.certificates import certify
from hcmpc.settings.certify import CertifyOptions

CASE = Case(7, 2, 1, 4, 2, "cis")
#: the certificates that need neither decay rates nor the baseline
SIGMA_FREE = ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit")


@pytest.fixture(scope="module")
def problem():
    return build_problem(CASE)


@pytest.fixture(scope="module")
def default(problem):
    return certify(HCMPC(problem), simulate=False)


@pytest.fixture(scope="module")
def everything(problem):
    return certify(HCMPC(problem), simulate=False, sigma="auto", baseline=True)


def test_default_skips_the_sigma_constants_and_the_baseline(default):
    ratios = {n for n, e in default.evidence.ratios.items() if not e.empty}  # bounded ones
    assert {"rdp", "implicit_alpha", "implicit_omega"} <= ratios
    assert not any(n.split("[")[0] in ("delta", "kappa", "c1", "c2", "c3", "c4", "lcss_eq1",
                                       "lcss_eq2") for n in ratios)
    skipped = default.evidence_details["skipped_ratios"]
    assert "c1[0]" in skipped and "lcss_eq1" in skipped and "delta" in skipped
    assert "alpha_lcss" not in default.certificates


def test_the_report_names_the_flags_that_ask_for_them(default):
    flags = {CertifyOptions.field(n).flag for n in ("sigma", "baseline")}
    text = " ".join(default.notes)
    for flag in flags:
        assert flag in text
    assert "not computed" in text


def test_the_computed_certificates_do_not_change(default, everything):
    assert "skipped_ratios" not in everything.evidence_details
    assert "alpha_lcss" in everything.certificates
    for name in SIGMA_FREE:
        a, b = default[name], everything[name]
        assert (a.status, a.value, a.witness_value) == (b.status, b.value, b.witness_value)


def test_pointwise_methods_still_compute_the_baseline(problem):
    report = certify(HCMPC(problem), method="estimate", samples=4, simulate=False)
    assert "alpha_lcss" in report.certificates
    assert CertifyOptions(baseline=False).wants_baseline("estimate") is False
    assert CertifyOptions().wants_baseline("global") is False
