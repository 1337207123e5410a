"""The reproduction runs on their reduced (``fast``) settings, and the paper's VI-A numbers.

The scalar numbers are the paper-number tests: every printed number of Section VI-A
must be reproduced at the paper's printed precision (exact mpQP certificates, so the
fast mode changes only the plotting grids).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from hcmpc import reproduce
from hcmpc.exceptions import ConfigError
from hcmpc.reproduce._common import Comparison, json_ready, matches_printed, printed_decimals


def _load(out: Path) -> dict:
    text = (out / "results.json").read_text(encoding="utf-8")
    assert "NaN" not in text and "Infinity" not in text
    return json.loads(text)


def _figures_exist(out: Path, results: dict) -> None:
    report = (out / "report.md").read_text(encoding="utf-8")
    assert results["figures"]
    for name in results["figures"].values():
        assert (out / name).is_file() and (out / name).stat().st_size > 10_000
        assert f"]({name})" in report  # embedded with a relative link
    assert "Runtime of this run" in report


@pytest.fixture(scope="module")
def scalar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("scalar")
    calls: list[tuple[str, float]] = []
    summary = reproduce.run("scalar", out, fast=True, progress=lambda m, f: calls.append((m, f)))
    return out, summary, _load(out), calls


@pytest.fixture(scope="module")
def quadrotor_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quadrotor")
    summary = reproduce.run("quadrotor", out, fast=True)
    return out, summary, _load(out)


@pytest.fixture(scope="module")
def di_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("di")
    summary = reproduce.run("double-integrator", out, fast=True)
    return out, summary, _load(out)


# --- scalar: files and the paper's numbers -------------------------------------------------------


def test_scalar_writes_files_and_keys(scalar_run):
    out, summary, res, _ = scalar_run
    assert {"report.md", "results.json"} <= set(summary["files"])
    for key in ("implicit", "explicit_6_3", "holdability", "comparisons", "checks", "runtime_s",
                "environment"):
        assert key in res
    assert set(res["implicit"]) == {"(5,3)", "(11,4)"}
    curves = res["implicit"]["(5,3)"]["curves"]
    assert len(curves["x0"]) == len(curves["J"]) == len(curves["upper"]) == 11
    assert [r["N"] for r in res["holdability"]["scan"]] == list(range(6, 12))
    _figures_exist(out, res)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "| quantity | ours | paper | difference | match at printed precision? |" in report


def test_scalar_every_printed_number_matches(scalar_run):
    _, summary, res, _ = scalar_run
    primary = [c for c in res["comparisons"] if c["primary"]]
    assert len(primary) >= 30
    failed = [c["quantity"] for c in primary if c["match_at_printed_precision"] is not True]
    assert not failed, failed
    assert summary["matched"] == summary["compared"] == len(primary)


@pytest.mark.parametrize(
    "path, digits, paper",
    [
        (("implicit", "(5,3)", "alpha_implicit"), 3, 0.138),
        (("implicit", "(5,3)", "omega_implicit"), 3, 0.256),
        (("implicit", "(5,3)", "lower_bound_gain_percent"), 1, 34.4),
        (("implicit", "(11,4)", "alpha_implicit"), 3, 0.998),
        (("implicit", "(11,4)", "omega_implicit"), 3, 0.001),
        (("explicit_6_3", "delta"), 3, 0.014),
        (("explicit_6_3", "kappa"), 2, 0.55),
        (("explicit_6_3", "C1"), 1, 1.2),
        (("explicit_6_3", "C2"), 1, 3.7),
        (("explicit_6_3", "C3"), 2, 0.32),
        (("explicit_6_3", "C4"), 2, 0.92),
        (("explicit_6_3", "alpha_theorem1"), 6, 0.671444),
        (("explicit_6_3", "omega_theorem2"), 6, 0.043186),
        (("explicit_6_3", "lower_bound_gain_percent"), 2, 4.51),
        (("holdability", "c"), 2, 6.53),
        (("holdability", "delta"), 2, 5.53),
        (("holdability", "delta_quadratic"), 0, 33.0),
    ],
)
def test_scalar_paper_number(scalar_run, path, digits, paper):
    value = scalar_run[2]
    for key in path:
        value = value[key]
    assert round(value, digits) == pytest.approx(paper, abs=1e-12)


def test_scalar_holdability_scan(scalar_run):
    h = scalar_run[2]["holdability"]
    scan = {r["N"]: r for r in h["scan"]}
    assert h["first_N_alpha_positive"]["alpha_delta_holdability"] == 9
    assert h["sigma1"] == pytest.approx(0.407448, abs=5e-7)
    r9, r11 = scan[9], scan[11]
    assert (round(r9["C1"], 2), round(r9["C2"], 2), round(r9["C3"], 2), round(r9["C4"], 2)) == \
        (1.01, 1.91, 0.15, 0.47)
    assert round(r9["kappa"], 2) == 0.41
    assert round(r9["alpha_delta_holdability"], 2) == 0.51
    assert round(r9["omega_theorem2"], 6) == 0.002148
    assert round(r11["C3"], 2) == 0.04
    assert round(r11["alpha_delta_holdability"], 2) == 0.92
    assert round(r11["alpha_delta_quadratic"], 2) == 0.54
    assert round(r11["omega_theorem2"], 6) == 0.000344
    # sigma1 = 0.41 taken literally gives C1 = 1.00 and alpha 0.502, not 0.51
    literal = h["sigma1_variants_9_4"]["0.41"]
    assert round(literal["C1"], 2) == 1.0 and round(literal["alpha_theorem1"], 2) == 0.5


def test_scalar_c2_readings(scalar_run):
    r = scalar_run[2]["explicit_6_3"]["c2_readings"]
    assert r["C2_a"] == pytest.approx(r["C2_library"], rel=1e-9)
    assert round(r["C2_b"], 2) == 2.61 and round(r["alpha_b"], 2) == 0.77
    assert round(r["alpha_a"], 6) == 0.671444


def test_scalar_bounds_hold(scalar_run):
    checks = scalar_run[2]["checks"]
    assert checks and all(c["holds"] and c["required"] for c in checks)
    assert scalar_run[1]["checks_hold"]


def test_progress_callback(scalar_run):
    calls = scalar_run[3]
    fractions = [f for _, f in calls]
    assert fractions and all(0.0 <= f <= 1.0 for f in fractions)
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert all(isinstance(m, str) and m for m, _ in calls)


# --- quadrotor and double integrator (fast modes) ------------------------------------------------


def test_quadrotor_fast(quadrotor_run):
    out, summary, res = quadrotor_run
    _figures_exist(out, res)
    assert summary["checks_hold"], summary["not_holding"]
    required = {c["key"] for c in res["checks"] if c["required"]}
    assert {"alpha_close_to_1", "upper_within_0.1pct", "discard_term"} <= required
    for key in ("cert_17_2", "cert_17_2_estimate", "cert_17_14", "table1"):
        assert key in res
    c = res["cert_17_2"]
    for key in ("C1", "C2", "delta", "sigma1", "sigma2", "alpha_theorem1", "value",
                "closed_loop_cost", "upper_bound", "omega_implicit"):
        assert key in c
    assert c["alpha_theorem1_admissible"] and c["alpha_theorem1"] <= c["alpha_rdp"]
    assert not res["cert_17_14"]["alpha_theorem1_admissible"]
    table = res["table1"]
    assert table["primary"] == "sqp" and "ipopt" in table["backends"]
    for rows in table["backends"].values():
        assert all(r["safe"] and r["all_completed"] for r in rows if r["available"])
    rows = table["backends"]["sqp"]
    assert {"max_ms", "mean_ms", "closed_loop_cost"} <= set(rows[0])
    assert {c["key"] for c in res["checks"]} >= {"table1_cost_vs_ipopt_sqp"}
    assert all(not r["comparable"] for r in res["comparisons"])


def test_double_integrator_fast(di_run):
    out, summary, res = di_run
    _figures_exist(out, res)
    assert summary["checks_hold"], summary["not_holding"]
    paper = res["variants"]["paper"]["horizons"]
    assert [r["Ntilde"] for r in paper["10"]] == list(range(2, 10))
    row = paper["10"][0]
    for key in ("constrained_states", "alpha_theorem1", "alpha_theorem1_prop4", "alpha_lcss",
                "delta", "value", "closed_loop_cost", "prop4", "activity"):
        assert key in row
    checks = {c["key"]: c["holds"] for c in res["checks"]}
    assert checks["paper.cbf_inactive"] and checks["paper.delta_zero"]
    assert checks["speed-limit.delta"]
    # the paper's example: delta = 0, so Theorem 1 reduces to eq:alp_red and is admissible
    assert all(r["delta"] == 0.0 and r["alpha_theorem1_admissible"] for r in paper["10"])


# --- dispatch and helpers ------------------------------------------------------------------------


def test_unknown_name_raises():
    with pytest.raises(ConfigError, match="reproduce.name"):
        reproduce.run("pendulum")
    with pytest.raises(ValueError):
        reproduce.run("")


def test_all_writes_index(tmp_path, monkeypatch):
    def fake(name):
        def runner(out, fast, progress):
            (out / "report.md").write_text("# fake\n")
            progress("half", 0.5)
            return {"runtime_s": 0.1, "matched": 1, "compared": 1, "checks_hold": True,
                    "checks_passed": 2, "checks_total": 2}
        return runner

    monkeypatch.setattr(reproduce, "_runner", fake)
    seen: list[float] = []
    summary = reproduce.run("all", tmp_path, fast=True, progress=lambda m, f: seen.append(f))
    assert set(summary["parts"]) == set(reproduce.NAMES)
    for name in reproduce.NAMES:
        assert (tmp_path / name / "report.md").is_file()
    index = (tmp_path / "report.md").read_text()
    assert "Total runtime" in index and "[scalar/report.md](scalar/report.md)" in index
    assert json.loads((tmp_path / "results.json").read_text())["name"] == "all"
    assert seen == sorted(seen) and seen[-1] == 1.0


def test_default_out_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(reproduce, "_runner", lambda name: lambda out, fast, progress: {
        "runtime_s": 0.0, "matched": 0, "compared": 0, "checks_hold": True,
        "checks_passed": 0, "checks_total": 0})
    summary = reproduce.run("scalar")
    assert Path(summary["out_dir"]) == Path("hcmpc-results") / "scalar"
    assert (tmp_path / "hcmpc-results" / "scalar").is_dir()


@pytest.mark.parametrize("ours, paper, expected", [
    (0.138118, "0.138", True), (0.997611, "0.998", True), (0.000881, "0.001", True),
    (0.501909, "0.51", False), (33.0, "33", True), (None, "0.1", None), (math.nan, "0.1", None),
    (-0.0001, "0", True),
])
def test_matches_printed(ours, paper, expected):
    assert matches_printed(ours, paper) is expected


def test_printed_decimals_and_comparison():
    assert printed_decimals("0.671444") == 6 and printed_decimals("33") == 0
    row = Comparison("k", "q", 0.5019, "0.51")
    assert row.match is False and row.difference == pytest.approx(-0.0081)
    assert Comparison("k", "q", 1.0, "2", comparable=False).match is None


def test_json_ready_replaces_non_finite():
    import numpy as np

    data = json_ready({"a": float("nan"), "b": np.array([1.0, np.inf]), (1, 2): np.float64(2.5)})
    assert data == {"a": None, "b": [1.0, None], "(1, 2)": 2.5}
    json.dumps(data, allow_nan=False)
