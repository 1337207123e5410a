"""Every number Section VI-A prints, from the exact a priori method.

The paper rounds; each assertion uses the printed precision. Where the paper's
parameter is itself rounded (sigma1 = 0.41 at (9,4)) both values are checked;
docs/reproduction.md explains each case.
"""

import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.certificates import certify
from hcmpc.certificates.evidence.holdability import holdability_delta, quadratic_delta
from hcmpc.examples import scalar


def report(N, Nt, sigma=None, **kw):
    return certify(HCMPC(scalar.problem(N, Nt)), sigma=sigma, **kw)


@pytest.fixture(scope="module")
def r53():
    return report(5, 3, x0=[5.0])


@pytest.fixture(scope="module")
def r114():
    return report(11, 4, sigma=(0.407448, 0.99, 0.64, 0.99), epsilon=5.0, delta="holdability")


@pytest.fixture(scope="module")
def r63():
    return report(6, 3, sigma=(0.42, 0.99, 0.65, 0.99))


def test_53_implicit(r53):
    assert r53.method == "exact"
    assert round(r53["alpha_implicit"].value, 3) == 0.138
    assert round(r53["omega_implicit"].value, 3) == 0.256
    assert r53["alpha_implicit"].admissible and r53["omega_implicit"].admissible
    # the worst alpha sits on the critical-region boundary x = +-4.398765
    assert abs(r53["alpha_implicit"].worst_state[0]) == pytest.approx(4.398765, abs=1e-6)
    improvement = 1.0 / (1.0 - r53["omega_implicit"].value) - 1.0
    assert round(100 * improvement, 1) == 34.4


def test_114_implicit(r114):
    assert round(r114["alpha_implicit"].value, 3) == 0.998
    assert round(r114["omega_implicit"].value, 3) == 0.001


def test_63_constants_and_theorems(r63):
    c = r63.constants
    assert round(c["delta"], 3) == 0.014
    assert round(c["kappa"], 2) == 0.55
    assert (round(c["C1"], 1), round(c["C2"], 1), round(c["C3"], 2), round(c["C4"], 2)) == (
        1.2, 3.7, 0.32, 0.92)
    assert round(r63["alpha_theorem1"].value, 6) == 0.671444
    assert round(r63["omega_theorem2"].value, 6) == 0.043186
    # "Theorem 2 increases the naive lower-bound coefficient by approximately 4.51%"
    assert round(100 * (1 / (1 - r63["omega_theorem2"].value) - 1), 2) == 4.51


def test_holdability_constants():
    mpc = HCMPC(scalar.problem(9, 4))
    hold = holdability_delta(mpc, epsilon=5.0)
    assert round(hold.c, 2) == 6.53 and round(hold.delta, 2) == 5.53
    assert quadratic_delta(mpc, hold.c, 5.0) == pytest.approx(33.0)


@pytest.mark.parametrize("sigma1", [0.407448, 0.41])
def test_holdability_scan_first_positive_N_is_9(sigma1):
    alphas = {}
    for N in range(6, 12):
        r = report(N, 4, sigma=(sigma1, 0.99, 0.60, 0.99), delta="holdability",
                   epsilon=5.0, baseline=False)
        alphas[N] = r["alpha_theorem1"].value
    first = min(N for N, a in alphas.items() if a > 0)
    assert first == 9, alphas


def test_94_with_holdability_delta():
    r = report(9, 4, sigma=(0.4078, 0.99, 0.60, 0.99), delta="holdability", epsilon=5.0)
    c = r.constants
    assert (round(c["C1"], 2), round(c["C2"], 2), round(c["C3"], 2), round(c["C4"], 2)) == (
        1.01, 1.91, 0.15, 0.47)
    assert round(c["kappa"], 2) == 0.41
    assert round(r["alpha_theorem1"].value, 2) == 0.51
    assert round(r["omega_theorem2"].value, 6) == 0.002148
    # the printed sigma1 = 0.41 is rounded: used exactly it gives 0.502
    exact = report(9, 4, sigma=(0.41, 0.99, 0.60, 0.99), delta="holdability",
                   epsilon=5.0, baseline=False)
    assert round(exact["alpha_theorem1"].value, 3) == 0.502


def test_114_holdability_and_quadratic_delta(r114):
    assert round(r114["alpha_theorem1"].value, 2) == 0.92
    assert round(r114["omega_theorem2"].value, 6) == 0.000344
    c = r114.constants
    assert round(c["C3"], 2) == 0.04
    mpc = HCMPC(scalar.problem(11, 4))
    from hcmpc.certificates.formulas.closed_form import theorem1_alpha

    alpha33 = theorem1_alpha(c["C1"], c["C2"], 0.407448, 0.99, c["delta_quadratic"], 11, 4)
    assert c["delta_quadratic"] == pytest.approx(33.0)
    assert round(alpha33, 2) == 0.54
    assert mpc.N == 11


CERTIFIED = [
    (5, 3, None),
    (11, 4, None),
    (6, 3, (0.42, 0.99, 0.65, 0.99)),
    (9, 4, (0.4078, 0.99, 0.60, 0.99)),
    (11, 4, (0.407448, 0.99, 0.64, 0.99)),
]


@pytest.mark.parametrize("N, Nt, sigmas", CERTIFIED)
@pytest.mark.parametrize("x0", scalar.X0_SET)
def test_closed_loop_inside_two_sided_bound(N, Nt, sigmas, x0):
    mpc = HCMPC(scalar.problem(N, Nt))
    r = certify(mpc, sigma=sigmas, baseline=False, simulate=False)
    J = simulate(mpc, [x0], 300).closed_loop_cost
    V = mpc.solve([x0]).value
    pairs = [("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit"),
             ("alpha_theorem1", "omega_theorem2")]
    checked = 0
    for a_name, o_name in pairs:
        a, o = r[a_name], r[o_name]
        if a.admissible and o.admissible:
            assert V / a.value >= J * (1 - 1e-9)
            assert J >= V / (1 - o.value) * (1 - 1e-9)
            assert a.value <= 1 - o.value + 1e-9
            checked += 1
    assert checked >= 2


def test_non_admissible_alpha_is_reported_not_clipped():
    r = report(5, 3, baseline=True)
    lcss = r["alpha_lcss"]
    assert lcss.value is not None and lcss.value < 0 and not lcss.admissible
    assert "no closed-loop bound" in lcss.reason
    r6 = report(6, 3, sigma=(0.42, 0.99, 0.65, 0.99), delta="holdability", epsilon=5.0)
    assert r6["alpha_theorem1"].value < 0 and not r6["alpha_theorem1"].admissible


def test_report_json_shape(r53):
    import json

    d = r53.to_dict()
    json.dumps(d, allow_nan=False)
    for key in ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_theorem1",
                "omega_theorem2", "alpha_lcss"):
        assert set(d["certificates"][key]) >= {"value", "admissible", "reason", "worst_state"}
    assert d["certificates"]["alpha_theorem1"]["value"] is None  # no sigmas given
    assert "sigma" in d["certificates"]["alpha_theorem1"]["reason"]
    assert d["bounds"]["upper"] >= d["bounds"]["closed_loop_cost"] >= d["bounds"]["lower"]
    assert np.isfinite(d["bounds"]["value"])
