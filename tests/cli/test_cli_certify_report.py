"""``hcmpc certify``'s summary and JSON in the five situations of docs/certificates.md.

A non-invariant ``X1`` (a priori, a posteriori, and with an infeasible ``x0``), a truncated
pendulum ``J`` and an omega without a certified alpha: each is checked in the text and in the
``--json`` object, against the sentence of the docs page that describes it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcmpc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
DOCS = " ".join((ROOT / "docs" / "certificates.md").read_text().split())
PENDULUM = ROOT / "examples" / "pendulum" / "pendulum.toml"


def quoted(sentence: str) -> None:
    assert " ".join(sentence.split()) in DOCS, sentence


@pytest.fixture(scope="module")
def msd_box(tmp_path_factory: pytest.TempPathFactory) -> str:
    """examples/mass_spring_damper.toml with a box X1 that is not control invariant."""
    text = (ROOT / "examples" / "mass_spring_damper.toml").read_text()
    start, end = text.index("# |x0| <= 1"), text.index("[sets.X2]")
    path = tmp_path_factory.mktemp("msd") / "msd_box.toml"
    path.write_text(text[:start] + "[sets.X1]\nlower = [-1.0, -1.5]\nupper = [1.0, 1.5]\n\n"
                    + text[end:])
    return str(path)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, dict]:
    code = main(["certify", *argv])
    text = capsys.readouterr().out
    code_json = main(["certify", *argv, "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code_json == code
    return code, text, payload


def test_non_invariant_a_priori(capsys, msd_box):
    quoted("a priori, if it fails: every a priori certificate is not certified")
    code, text, payload = run(capsys, msd_box, "--no-baseline")
    assert code == 0
    inv = payload["assumptions"]["invariance"]
    assert inv["status"] == "fails" and inv["witness"] == [1.0, 1.5]
    assert f"hcmpc invariant {msd_box} --within X1" in inv["fix"]
    assert {c["status"] for c in payload["certificates"].values()} == {"not certified"}
    assert "[A1] Assumption 2: X1 is control invariant under U: FAILS" in text
    assert f"fix: compute X1's maximal control invariant subset: hcmpc invariant {msd_box}" in text
    assert 'kind = "invariant"' in text and "n/a not applicable" not in " ".join(text.split())
    assert "bounds at x0" in text and "\nbounds at x0 = [0.9, -0.5]:\n  V(x0)" in text


def test_non_invariant_a_posteriori(capsys, msd_box):
    quoted("a posteriori, if it fails: the certificates keep their status")
    code, text, payload = run(capsys, msd_box, "--mode", "a-posteriori", "--no-baseline")
    assert code == 0
    assert payload["assumptions"]["invariance"]["status"] == "fails"
    assert payload["certificates"]["alpha_rdp"]["status"] == "certified"
    assert "Assumption 2: X1 is control invariant under U: FAILS" in text
    assert "they hold along this closed loop, which stayed feasible, for this x0 only" in text


def test_infeasible_x0_with_non_invariant_X1(capsys, msd_box):
    quoted("A posteriori, if it fails: there is no closed loop: every certificate is not "
           "applicable; an error-level finding")
    code, text, payload = run(capsys, msd_box, "--mode", "a-posteriori", "--x0", "1,1.5")
    assert code == 1
    a = payload["assumptions"]
    assert a["x0_feasible"]["status"] == "fails" and a["invariance"]["status"] == "fails"
    assert payload["findings"][0]["level"] == "error"
    assert "x0 is feasible: V_N^Ntilde(x0) exists: FAILS" in text
    assert "Assumption 2: X1 is control invariant under U: FAILS" in text
    assert "hcmpc invariant" in text and "x_1..x_1" not in text


def test_truncated_pendulum_J(capsys):
    quoted("J is a truncated sum, a lower estimate of the infinite-horizon cost: it is checked "
           "against the upper bound only (J below the lower bound is not a violation)")
    code, text, payload = run(capsys, str(PENDULUM), "--mode", "a-posteriori", "--steps", "15",
                              "--no-baseline")
    b = payload["bounds"]
    assert code == 0 and b["closed_loop_truncated"] is True
    assert b["closed_loop_cost"] < b["lower"]  # a lower estimate of J, below the bound: expected
    assert payload["assumptions"]["J_complete"]["status"] == "fails"
    J_line = next(ln for ln in text.splitlines() if ln.strip().startswith("J "))
    assert "truncated after 15 steps: a lower estimate of the infinite-horizon J" in J_line
    assert "KKT" not in text and "HPIPM" not in text  # solver internals: --verbose only


def test_omega_without_alpha(capsys):
    quoted("A certified omega with no certified alpha is shown with its caveat")
    code, text, payload = run(capsys, "scalar", "--N", "3", "--Ntilde", "2", "--no-baseline")
    omega = payload["certificates"]["omega_rdp"]
    assert omega["status"] == "certified" and "Lemma 2" in omega["caveat"]
    assert payload["bounds"]["lower"] == payload["bounds"]["value"]
    line = next(ln for ln in text.splitlines() if ln.startswith("  omega_rdp"))
    assert "certified, " in line
    assert "bounds nothing yet: the lower bound V/(1-omega) needs a certified alpha > 0" in text
    assert code == 0


def test_verbose_keeps_solver_internals(capsys, msd_box):
    main(["certify", msd_box, "--no-baseline"])
    short = capsys.readouterr().out
    main(["certify", msd_box, "--no-baseline", "--verbose"])
    long = capsys.readouterr().out
    assert "exitflag" not in short and "exitflag" in long
