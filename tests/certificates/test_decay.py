"""sigma = "auto": no decay rates on a grid give a better Theorem 1 alpha or Theorem 2 omega."""

import itertools

import numpy as np
import pytest

from hcmpc import HCMPC
from hcmpc.certificates import certify
from hcmpc.certificates.formulas.closed_form import sigma_constants, theorem1_alpha, theorem2_omega
from hcmpc.certificates.formulas.decay import choose
from hcmpc.examples import scalar


@pytest.fixture(scope="module")
def auto_report():
    return certify(HCMPC(scalar.problem(6, 3)), sigma="auto", baseline=False, simulate=False)


def test_auto_beats_the_papers_rates(auto_report):
    paper = certify(HCMPC(scalar.problem(6, 3)), sigma=(0.42, 0.99, 0.65, 0.99), baseline=False,
                    simulate=False)
    assert auto_report["alpha_theorem1"].admissible
    assert auto_report["alpha_theorem1"].value >= paper["alpha_theorem1"].value - 1e-12
    assert auto_report["omega_theorem2"].value >= paper["omega_theorem2"].value - 1e-12
    assert any(n.startswith("sigma = auto chose") for n in auto_report.notes)


def test_no_grid_point_does_better(auto_report):
    ev = auto_report.evidence
    N, Nt = 6, 3
    extremes = {k: (e.sup.value if k.startswith(("c1", "c2")) else e.inf.value)
                for k, e in ev.ratios.items() if k[:2] in ("c1", "c2", "c3", "c4")}
    delta = auto_report.constants["delta"]
    kappa = auto_report.constants["kappa"]
    best_alpha = auto_report["alpha_theorem1"].value
    best_omega = auto_report["omega_theorem2"].value
    grid = np.linspace(0.05, 0.999, 25)
    for s1, s2 in itertools.product(grid, grid):
        C = sigma_constants(extremes, N, Nt, (s1, s2, 0.5, 0.5))
        assert theorem1_alpha(C["C1"], C["C2"], s1, s2, delta, N, Nt) <= best_alpha + 1e-9
    for s3, s4 in itertools.product(grid, grid):
        C = sigma_constants(extremes, N, Nt, (0.5, 0.5, s3, s4))
        assert theorem2_omega(C["C3"], C["C4"], kappa, s3, s4, N, Nt) <= best_omega + 1e-9


def test_choose_on_synthetic_extremes():
    # lambda_n / lambda_0 decaying by 0.5 per step: C1 sigma1^m is flat below sigma1 = 0.5
    ext = {f"c1[{n}]": 0.5**n for n in range(3)} | {f"c3[{n}]": 0.25**n for n in range(3)}
    ext |= {f"c2[{n}]": 1.0 for n in range(2)} | {f"c4[{n}]": 1.0 for n in range(2)}
    sigma = choose(ext, 4, 2, delta=0.0).sigma
    assert sigma[0] == pytest.approx(0.5) and sigma[2] == pytest.approx(0.25)
    assert all(0.0 < s < 1.0 for s in sigma)
