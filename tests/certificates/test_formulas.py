import math

import pytest

from hcmpc.certificates.formulas import closed_form as F
from hcmpc.certificates.report.report import alpha_certificate, omega_certificate


def test_theorem1_matches_printed_form():
    C1, C2, s1, s2, d, N, Nt = 1.2, 3.7, 0.42, 0.99, 0.014, 6, 3
    printed = 1 - C1 * C2 * s1 ** (N - Nt) * s2 * (d * (1 - s2**Nt) / (1 - s2) + s2 ** (Nt - 1))
    assert F.theorem1_alpha(C1, C2, s1, s2, d, N, Nt) == pytest.approx(printed, rel=1e-14)
    assert F.reduced_alpha(C1, C2, s1, s2, N, Nt) == pytest.approx(
        F.theorem1_alpha(C1, C2, s1, s2, 0.0, N, Nt))


def test_theorem2_and_bounds():
    assert F.theorem2_omega(0.32, 0.92, 0.55, 0.65, 0.99, 6, 3) == pytest.approx(
        0.32 * 0.92 * 0.55 * 0.65**3 * 0.99**3)
    s1, s2 = 0.5, 0.8
    ub = F.upper_bound(1.5, 2.0, s1, s2, 6, 3, 10.0, 0.5)
    expected = 1.5 * ((1 - s1**4) / (1 - s1) + 2.0 * s1**3 * s2 * (1 - s2**2) / (1 - s2)) * 10.0 / 0.5
    assert ub == pytest.approx(expected)
    s3, s4 = 0.6, 0.9
    lb = F.lower_bound(0.3, 0.9, s3, s4, 0.5, 6, 3, 4.0, 0.1)
    expected = 0.3 * 0.5 * ((1 - s3**3) / (1 - s3) + 0.9 * s3**3 * s4 * (1 - s4**3) / (1 - s4)) * 4.0 / 0.9
    assert lb == pytest.approx(expected)


def test_stabilizing_horizon_guarantees_nonnegative_alpha():
    C1, C2, s1, s2, d = 1.2, 3.7, 0.42, 0.7, 0.3
    h = F.stabilizing_horizon(C1, C2, s1, s2, d)
    assert h == math.ceil(math.log(C1 * C2 * (d / (1 - s2) + 1)) / math.log(1 / max(s1, s2)))
    for Nt in range(2, 8):
        N = h + Nt - 1
        assert F.theorem1_alpha(C1, C2, s1, s2, d, N, Nt) >= 0
    assert F.stabilizing_horizon(1.0, 1.0, 0.0, 0.0, 0.0) == 0


def test_lcss_alpha():
    assert F.lcss_alpha(0.5, 10, 3) == pytest.approx(1 - 0.5**8 / 1.5**6)


@pytest.mark.parametrize("value, ok", [(0.5, True), (1.0, True), (0.0, False), (-0.2, False),
                                       (1.3, False)])
def test_alpha_admissibility_never_clips(value, ok):
    c = alpha_certificate("alpha", value, method="exact")
    assert c.admissible is ok and c.value == value
    assert bool(c.reason) is (not ok)


@pytest.mark.parametrize("value, ok", [(0.0, True), (0.99, True), (1.0, False), (-0.1, False)])
def test_omega_admissibility(value, ok):
    c = omega_certificate("omega", value, method="exact")
    assert c.admissible is ok and c.value == value


def test_omega_below_zero_says_its_gap_not_a_tolerance():
    """A proven side of -0.0195 against an attained 0 is a gap of 0.0195, not round-off."""
    c = omega_certificate("omega", -0.0195, method="global", witness_value=0.0)
    assert not c.admissible
    assert "gap 0.0195" in c.reason and "tolerance" not in c.reason


def test_non_invariant_tail_set_makes_theorem1_not_applicable():
    """V_1 at the end of the V_{Nt-1}(x_s) optimiser is infeasible when X2 is not invariant."""
    from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
    from hcmpc.certificates import certify

    problem = HCMPCProblem(
        LinearDynamics([[1.66574198]], [[0.83880414]]), QuadraticCost([[2.85963441]], [[16.2132444]]),
        Box([-1.5742745534], [1.5742745534]),
        Box([-1.498218823], [1.498218823]), Box([-4.149066327], [3.007793247]), 5, 4)
    report = certify(HCMPC(problem), sigma=(0.5, 0.9, 0.5, 0.9), simulate=False)
    assert report["alpha_theorem1"].value is None and not report["alpha_theorem1"].admissible
    assert "auxiliary solves failed" in report["alpha_theorem1"].reason
    assert report["alpha_implicit"].admissible  # the value-function certificates still apply


def test_a_priori_needs_invariant_X1():
    from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
    from hcmpc.certificates import certify

    # |u| <= 1 cannot hold x = 5 under x+ = 1.5 x + u: X1 = [-5, 5] is not control invariant
    problem = HCMPCProblem(LinearDynamics([[1.5]], [[1.0]]), QuadraticCost([[1.0]], [[1.0]]),
                           Box([-1.0], [1.0]), Box([-5.0], [5.0]), Box([-15.0], [15.0]), 5, 3)
    report = certify(HCMPC(problem), simulate=False)
    assert report.assumptions["invariance"]["invariant"] is False
    assert report.assumptions["invariance"]["witness"] in ([5.0], [-5.0])
    for cert in report.certificates.values():
        assert not cert.admissible
        assert "not control invariant" in cert.reason or cert.status == "not applicable"
    assert "not control invariant" in report["alpha_implicit"].reason


def test_a_posteriori_reuse_recomputes_only_the_constants():
    from hcmpc import HCMPC
    from hcmpc.certificates import certify
    from hcmpc.examples import double_integrator as di

    mpc = HCMPC(di.speed_limit_variant(10, 8))
    first = certify(mpc, mode="a-posteriori", x0=di.X0, steps=60, baseline=False)
    again = certify(mpc, mode="a-posteriori", x0=di.X0, baseline=False, reuse=first,
                    discard="estimate")
    assert again.closed_loop is first.closed_loop and again.n_states == first.n_states
    assert again["alpha_rdp"].value == first["alpha_rdp"].value
    assert first.constants["delta"] > 0  # the variant's tail constraint binds
    assert first["alpha_theorem1"].admissible
    assert first["alpha_theorem1"].value <= first["alpha_rdp"].value


def test_certificates_refuse_approximate_backends():
    from hcmpc import HCMPC, ConfigError
    from hcmpc.certificates import certify
    from hcmpc.examples import scalar

    mpc = HCMPC(scalar.problem(5, 3))
    mpc.solver.is_approximate = True  # as the rti backend's solvers are
    with pytest.raises(ConfigError, match="approximate iterates"):
        certify(mpc)
