"""The assumptions section of a report, against what docs/certificates.md says it does.

Each test quotes the docs page's sentence for the situation it checks, then checks the
report's text (``str(report)``) and its JSON form (``report.to_dict()``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc.certificates import certify
from hcmpc.certificates.report.assemble import OMEGA_CAVEAT
from hcmpc.certificates.report.assumptions import EFFECTS, FAILS, HOLDS, STATEMENTS
from hcmpc.certificates.report.render import plain
from hcmpc.examples import scalar

DOCS = " ".join((Path(__file__).resolve().parents[2] / "docs" / "certificates.md")
                .read_text().split())

#: the mass-spring-damper of examples/mass_spring_damper.toml with a box X1 that is not
#: control invariant under |u| <= 2 (from x = (1, 1.5) the next state leaves X1)
A_MSD = [[0.9901484023238073, 0.09769998274526648], [-0.1953999654905329, 0.9510684092257007]]
B_MSD = [[0.004925798838096359], [0.09769998274526646]]


def msd_box() -> HCMPC:
    return HCMPC(HCMPCProblem(
        LinearDynamics(A_MSD, B_MSD), QuadraticCost(np.diag([1.0, 0.1]), [[0.1]]),
        Box([-2.0], [2.0]), Box([-1.0, -1.5], [1.0, 1.5]), Box([-2.0, -2.0], [2.0, 2.0]), 10, 4))


def quoted(sentence: str) -> str:
    """``sentence`` as the docs page has it (whitespace folded); fails when the page lacks it."""
    text = " ".join(sentence.split())
    assert text in DOCS, f"docs/certificates.md does not say: {text!r}"
    return text


def as_json(report) -> dict:
    return json.loads(json.dumps(report.to_dict(), default=lambda o: np.asarray(o).tolist()))


def test_every_effect_is_stated_in_the_docs():
    for effect in EFFECTS.values():
        quoted(effect)
    for statement in ("Assumption 2", "x0_feasible", "solver_success", "J_complete",
                      "nominal_loop", "hard_constraints"):
        assert statement in DOCS
    assert set(STATEMENTS) == {"invariance", "x0_feasible", "solver_success", "J_complete",
                               "hard_constraints", "nominal_loop"}


def test_non_invariant_X1_a_priori_uncertifies_every_certificate():
    quoted("a priori, if it fails: every a priori certificate is not certified")
    report = certify(msd_box(), x0=[0.9, -0.5], baseline=False)
    check = report.assumptions["invariance"]
    assert check.status == FAILS and check.witness == [1.0, 1.5]
    assert {c.status for c in report.certificates.values()} == {"not certified"}
    assert "hcmpc invariant CONFIG --within X1" in check.fix and 'kind = "invariant"' in check.fix
    data = as_json(report)["assumptions"]["invariance"]
    assert data["status"] == "fails" and data["invariant"] is False
    assert data["effect"] == EFFECTS["invariance", FAILS, "a-priori"]
    text = str(report)
    assert "[A1] Assumption 2: X1 is control invariant under U: FAILS" in text
    assert "fix: compute X1's maximal control invariant subset" in text
    assert 'kind = "invariant"' in text
    # the reason is said once and referred to: no certificate line repeats the witness text
    lines = [ln for ln in text.splitlines() if ln.startswith(("  alpha_", "  omega_"))]
    assert lines and all("not certified: [A1]" in ln and "misses a row" not in ln for ln in lines)
    assert "exitflag" not in text and "exitflag" in json.dumps(as_json(report))  # internals: JSON only


def test_non_invariant_X1_a_posteriori_keeps_trajectory_certificates():
    quoted("a posteriori, if it fails: the certificates keep their status: they hold along this "
           "closed loop, which stayed feasible, for this x0 only")
    report = certify(msd_box(), x0=[0.9, -0.5], mode="a-posteriori", baseline=False)
    check = report.assumptions["invariance"]
    assert check.status == FAILS and check.effect == EFFECTS["invariance", FAILS, "a-posteriori"]
    assert report["alpha_rdp"].status == "certified" and report.closed_loop.success
    data = as_json(report)
    assert data["assumptions"]["invariance"]["status"] == "fails"  # no longer {}
    assert data["assumptions"]["J_complete"]["status"] == HOLDS
    text = str(report)
    assert "[A1] Assumption 2: X1 is control invariant under U: FAILS" in text
    assert "they hold along this closed loop" in text and "hcmpc invariant" in text


def test_infeasible_x0_with_non_invariant_X1_names_both():
    quoted("A posteriori, if it fails: there is no closed loop: every certificate is not "
           "applicable; an error-level finding")
    report = certify(msd_box(), x0=[1.0, 1.5], mode="a-posteriori", baseline=False)
    assert not report.ok
    assert report.assumptions["x0_feasible"].status == FAILS
    assert report.assumptions["invariance"].status == FAILS
    assert {c.status for c in report.certificates.values()} == {"not applicable"}
    data = as_json(report)
    assert data["assumptions"]["x0_feasible"]["witness"] == [1.0, 1.5]
    assert data["findings"][0]["level"] == "error"
    text = str(report)
    assert "x0 is feasible: V_N^Ntilde(x0) exists: FAILS" in text
    assert "Assumption 2: X1 is control invariant under U: FAILS" in text
    assert "x_1..x_1" not in text and "keeps x_1 feasible" in text


def test_infeasible_x0_a_priori_reports_the_certificates_without_bounds():
    quoted("a priori, if it fails: no bound at x0: the certificates (uniform over X1) are "
           "reported, but V(x0) and the bounds are not; an error-level finding")
    report = certify(msd_box(), x0=[1.0, 1.5], baseline=False)
    assert not report.ok and report.bounds == {}
    assert report.assumptions["x0_feasible"].status == FAILS
    assert "bounds at x0" not in str(report)


def test_omega_without_alpha_says_it_bounds_nothing():
    quoted("A certified omega with no certified alpha is shown with its caveat")
    quoted("it bounds nothing yet, because the lower bound V/(1-omega) needs a certified "
           "alpha > 0 (Lemma 2)")
    report = certify(HCMPC(scalar.problem(3, 2)), x0=[5.0], baseline=False, simulate=False)
    assert not any(c.admissible for n, c in report.certificates.items() if n.startswith("alpha"))
    omega = report["omega_rdp"]
    assert omega.status == "certified" and omega.caveat == OMEGA_CAVEAT
    assert report.bounds["lower"] == report.bounds["value"]
    assert as_json(report)["certificates"]["omega_rdp"]["caveat"] == OMEGA_CAVEAT
    text = str(report)
    line = next(ln for ln in text.splitlines() if ln.startswith("  omega_rdp"))
    assert "certified, " in line and ("bounds nothing yet" in line or re.search(r"\[\d\]", line))
    assert "bounds nothing yet: the lower bound V/(1-omega)" in text
    assert text.count("needs a certified alpha > 0 (Lemma 2)") == 1  # once, referred to


def test_truncated_J_is_a_lower_estimate_and_no_violation():
    quoted("J is a truncated sum, a lower estimate of the infinite-horizon cost: it is checked "
           "against the upper bound only (J below the lower bound is not a violation)")
    # the scalar example from x0 = 5 does not reach the origin in 3 steps
    report = certify(HCMPC(scalar.problem(6, 3)), x0=[5.0], steps=3, baseline=False)
    b = report.bounds
    assert b["closed_loop_truncated"] and b["closed_loop_cost"] < b["lower"]  # not a violation
    assert report.ok and report.assumptions["J_complete"].status == FAILS
    assert as_json(report)["assumptions"]["J_complete"]["status"] == "fails"
    text = str(report)
    J_line = next(ln for ln in text.splitlines() if ln.strip().startswith("J "))
    assert "truncated after 3 steps: a lower estimate" in J_line


def test_print_report_is_a_multi_line_summary_and_html_a_table():
    report = certify(HCMPC(scalar.problem(6, 3)), x0=[5.0], sigma=(0.42, 0.99, 0.65, 0.99))
    text = str(report)
    assert text == report.summary() and len(text.splitlines()) > 15
    assert max(len(ln) for ln in text.splitlines()) < 400
    assert not re.search(r":\n(?!  )", text + "\n")  # no heading without content under it
    html = report._repr_html_()
    assert html.startswith("<table>") and "<th>certificate</th>" in html
    for column in ("status", "value", "method", "bound at x0"):
        assert f"<th>{column}</th>" in html
    assert html.count("<tr>") >= len(report.certificates) + 1


@pytest.mark.parametrize("text, verbose, kept", [
    ("f (sqp: QP failed (0 iterations); KKT residuals primal 0.28) at x", False, "f at x"),
    ("f (sqp: QP failed; KKT residuals primal 0.28) at x", True,
     "f (sqp: QP failed; KKT residuals primal 0.28) at x"),
    ("no optimum at [1, 2] (DAQP exitflag -1) (at x = [1, 2])", False,
     "no optimum at [1, 2] (at x = [1, 2])"),
])
def test_solver_internals_only_when_verbose(text, verbose, kept):
    assert plain(text, verbose) == kept


def test_html_lists_a_failed_assumptions_effect_and_fix():
    """Issue 29: the notebook table listed the finding of a failed assumption, not what to do."""
    import html as html_lib

    report = certify(HCMPC(scalar.problem(6, 3)), x0=[5.0], steps=3, baseline=False)
    failed = [a for a in report.assumptions.values() if a.status == FAILS]
    assert failed and any(a.fix for a in failed) and all(a.effect for a in failed)
    table = report._repr_html_()
    assert "<th>effect</th><th>fix</th>" in table
    for a in failed:
        assert html_lib.escape(a.effect) in table
        for line in a.fix.splitlines():
            assert html_lib.escape(line) in table


def test_a_relaxed_constraint_uncertifies_every_certificate() -> None:
    """Soft X1 that is not control invariant: the closed loop from x0 = [0.95, 1.5] (in X1)
    must leave X1 at x_1, the soft controller goes on, and nothing is certified."""
    import dataclasses

    from hcmpc import SoftSet

    soft = dataclasses.replace(msd_box().problem, soft_X1=SoftSet(soft=True))
    report = certify(HCMPC(soft), x0=[0.95, 1.5], mode="a-posteriori", baseline=False)
    check = report.assumptions["hard_constraints"]
    assert check.status == FAILS and check.reason.startswith("a constraint was relaxed (slack ")
    assert check.effect == EFFECTS["hard_constraints", FAILS, "a-posteriori"]
    assert report.closed_loop is not None and report.closed_loop.slack_max > 0.1
    assert {c.status for c in report.certificates.values()} == {"not certified"}
    assert all(c.reason.startswith("a constraint was relaxed (slack ")
               for c in report.certificates.values())
    assert "no constraint was relaxed: every slack of a soft set is zero: FAILS" in str(report)
    # from inside the control invariant part nothing is relaxed and the check holds
    calm = certify(HCMPC(soft), x0=[0.5, -0.5], mode="a-posteriori", baseline=False)
    assert calm.assumptions["hard_constraints"].status == HOLDS
    assert calm.closed_loop.slack_max == 0.0
    hard = certify(msd_box(), x0=[0.5, -0.5], mode="a-posteriori", baseline=False)
    assert "hard_constraints" not in hard.assumptions
    assert {n: c.status for n, c in calm.certificates.items()} == \
        {n: c.status for n, c in hard.certificates.items()}
