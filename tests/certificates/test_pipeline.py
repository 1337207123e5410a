"""certify(): labels, assumption checks and the report's own consistency checks."""

import json

import casadi as ca
import numpy as np
import pytest

from hcmpc import (
    HCMPC,
    Box,
    HCMPCProblem,
    LinearDynamics,
    NonlinearDynamics,
    QuadraticCost,
)
from hcmpc.certificates import certify
from hcmpc.certificates.evidence.estimate import measure_epsilon
from hcmpc.certificates.report import theorems
from hcmpc.certificates.report.assumptions import bound_findings
from hcmpc.certificates.report.report import ALPHA_TOL, alpha_certificate
from hcmpc.cli.main import main


def test_alpha_zero_within_round_off_is_not_certified():
    c = alpha_certificate("alpha_implicit", 6.7e-16, method="exact")
    assert not c.admissible and c.status == "not certified" and "zero within" in c.reason
    assert alpha_certificate("a", 10 * ALPHA_TOL, method="exact").admissible
    within = alpha_certificate("a", -0.5 * ALPHA_TOL, method="exact")
    assert not within.admissible and "zero within" in within.reason


def test_a_clearly_negative_alpha_is_not_called_zero_within_the_accuracy():
    """Issue 29: alpha = -0.148 was 'zero within 1e-06, the accuracy of its evidence'."""
    c = alpha_certificate("alpha_rdp", -0.148, method="trajectory", resolution=1e-6)
    assert not c.admissible and c.status == "not certified"
    assert "zero within" not in c.reason and "accuracy" not in c.reason
    assert c.reason.startswith("alpha = -0.148 < 0: no closed-loop bound")


@pytest.mark.parametrize("J, ok", [(10.0, True), (12.5, False), (7.0, False)])
def test_closed_loop_cost_outside_the_certified_bounds_is_an_error(J, ok):
    bounds = {"value": 8.0, "upper": 12.0, "lower": 8.5, "upper_by": {"alpha_rdp": 12.0},
              "lower_by": {"omega_rdp": 8.5}, "closed_loop_cost": J,
              "closed_loop_truncated": False}
    findings = bound_findings(bounds)
    assert (not findings) is ok
    assert all(f.level == "error" and "a certificate is wrong" in f.message for f in findings)


def _two_state(X1_upper: float) -> HCMPCProblem:
    A = np.array([[0.8, 0.1], [0.2, 1.2]])
    return HCMPCProblem(LinearDynamics(A, [[0.0], [1.0]]), QuadraticCost(np.eye(2), [[1.0]]),
                        Box([-1.0], [1.0]), Box([-X1_upper] * 2, [X1_upper] * 2),
                        Box([-6.0, -6.0], [6.0, 6.0]), 5, 3)


def test_global_certificates_on_an_invariant_box():
    report = certify(HCMPC(_two_state(1.0)), x0=[1.0, 1.0], sigma=(0.6, 0.9, 0.3, 0.9))
    assert report.method == "global" and report.assumptions["invariance"]["invariant"] is True
    for name in ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_theorem1",
                 "omega_theorem2", "alpha_reduced"):
        cert = report[name]
        assert cert.status == "certified", (name, cert.reason)
        assert cert.gap <= 1e-6 + 1e-12
        if name.startswith("alpha"):  # the safe side of an alpha is never above the attained one
            assert cert.value <= cert.witness_value + 1e-12
    b = report.bounds
    assert b["lower"] <= b["closed_loop_cost"] <= b["upper"] and report.ok
    # the tail constraint never binds: delta is 0, proven up to the forms' round-off (issue 31)
    assert 0.0 <= report.constants["delta"] <= theorems.DELTA_ZERO


def test_non_invariant_box_is_not_certified_and_names_the_witness():
    report = certify(HCMPC(_two_state(3.0)), simulate=False)  # x = (3, 3): 4.2 - 1 > 3
    inv = report.assumptions["invariance"]
    assert inv["invariant"] is False and inv["witness"] is not None
    assert not any(c.admissible for c in report.certificates.values())
    assert "not control invariant" in report["alpha_implicit"].reason
    assert str(np.round(inv["witness"], 12).tolist()) in report["alpha_implicit"].reason
    assert report.bounds == {}


def _nonlinear() -> HCMPCProblem:
    def f(x, u):
        return ca.vertcat(0.8 * x[0] + 0.1 * ca.sin(x[1]), 0.9 * x[1] + 0.2 * ca.sin(x[0]) + u[0])

    return HCMPCProblem(NonlinearDynamics(f, 2, 1), QuadraticCost(np.eye(2), [[1.0]]),
                        Box([-1.0], [1.0]), Box([-1.0, -1.0], [1.0, 1.0]),
                        Box([-3.0, -3.0], [3.0, 3.0]), 4, 2)


def test_nonlinear_a_priori_is_an_estimate_never_certified():
    report = certify(HCMPC(_nonlinear()), x0=[0.9, -0.5], samples=8, baseline=False)
    assert report.method == "estimate"
    eps = measure_epsilon(8, 0.99)
    assert report.evidence_details["epsilon_measure"] == pytest.approx(eps)
    assert "not a guarantee" in report.evidence_details["statement"]
    values = [c for c in report.certificates.values() if c.value is not None]
    assert values and all(c.status == "estimate" and not c.admissible for c in values)
    assert all("i.i.d." in c.statement for c in values)
    assert report.bounds["upper"] is None and report.bounds["upper_by"] == {}
    assert report.bounds["upper_estimate"] >= report.bounds["value"]
    with pytest.raises(Exception, match="global method needs"):
        certify(HCMPC(_nonlinear()), method="global", simulate=False)


def test_cli_labels_estimates(tmp_path, capsys):
    model = tmp_path / "model.py"
    model.write_text(
        "import casadi as ca\n"
        "def f(x, u):\n"
        "    return ca.vertcat(0.8*x[0] + 0.1*ca.sin(x[1]), 0.9*x[1] + 0.2*ca.sin(x[0]) + u[0])\n")
    cfg = tmp_path / "nl.toml"
    cfg.write_text(
        '[model]\nkind = "nonlinear"\nf = "model:f"\nnx = 2\nnu = 1\n'
        "[cost]\nQ = [1.0, 1.0]\nR = [[1.0]]\n[inputs]\nlower = [-1.0]\nupper = [1.0]\n"
        "[sets.X1]\nlower = [-1.0, -1.0]\nupper = [1.0, 1.0]\n"
        "[sets.X2]\nlower = [-3.0, -3.0]\nupper = [3.0, 3.0]\n"
        "[horizon]\nN = 4\nNtilde = 2\n[simulation]\nx0 = [0.9, -0.5]\nsteps = 60\n"
        "[certify]\nsamples = 6\nbaseline = false\n")
    out = tmp_path / "report.json"
    assert main(["certify", str(cfg), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ESTIMATE (not a guarantee)" in text and "i.i.d." in text
    data = json.loads(out.read_text())
    assert data["method"] == "estimate" and data["certificates"]["alpha_rdp"]["estimate"] is True
    assert data["certificates"]["alpha_rdp"]["admissible"] is False


def test_a_priori_on_an_unbounded_X1_is_one_line(capsys):
    assert main(["certify", "double-integrator", "--mode", "a-priori"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bounded X1" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("backend", ["ipopt", "osqp"])
def test_a_priori_with_any_converged_backend(backend):
    """The exact evidence builds its own explicit solvers; the backend only solves at x0."""
    from hcmpc.examples import scalar

    mpc = HCMPC(scalar.problem(5, 3), backend=backend)
    report = certify(mpc, x0=[5.0], simulate=False)
    assert report.method == "exact"
    assert report["alpha_implicit"].value == pytest.approx(0.13811763, abs=1e-7)


def test_a_posteriori_json_keeps_the_solvers_own_statuses():
    from hcmpc.examples import scalar

    report = certify(HCMPC(scalar.problem(5, 3)), mode="a-posteriori", x0=[5.0], steps=60)
    loop = json.loads(json.dumps(report.to_dict()))["closed_loop"]
    assert loop["status"] == "completed" and loop["steps"] == report.closed_loop.steps
    assert sum(loop["raw_status_counts"].values()) == loop["steps"]
    assert loop["raw_status"] in loop["raw_status_counts"]
