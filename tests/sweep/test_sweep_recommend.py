"""The recommendation: target alpha (a default one), smallest Ntilde, its bound, Proposition 5."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from hcmpc.exceptions import ConfigError
from hcmpc.sweep import SweepRow, recommend, sweep
from hcmpc.sweep.display import recommendation_line

ROOT = Path(__file__).resolve().parents[2]
#: what a recommendation says that is measured, not decided (excluded from comparisons)
TIMING_FIELDS = {"mean_solve_ms"}


def row(N: int, Nt: int, alpha: float | None, mean_ms: float, *, status: str = "completed",
        stab: float | None = None, x0: float = 5.0, cert_status: str = "certified",
        omega: float | None = 0.1, size: tuple[int, int] | None = None,
        value: float | None = None, cost: float | None = None) -> SweepRow:
    certs = {"alpha_rdp": {"value": alpha, "status": cert_status},
             "alpha_implicit": {"value": None if alpha is None else alpha / 2,
                                "status": "certified"},
             "omega_rdp": {"value": omega, "status": "certified"}}
    variables, constraints = size or (2 * N, 4 * N)
    return SweepRow(key=f"{N}-{Nt}-{x0}", N=N, Ntilde=Nt, x0=(x0,), mode="a-priori",
                    status=status, value_initial=value, closed_loop_cost=cost,
                    solve_time_ms_steady={"mean": mean_ms, "max": 2 * mean_ms},
                    problem_size={"variables": variables, "constraints": constraints},
                    certificate={"certificates": certs,
                                 "constants": {"stabilizing_horizon": stab}})


def test_cheapest_pair_meeting_the_target() -> None:
    rows = [row(6, 2, 0.80, 0.10), row(7, 2, 0.95, 0.30), row(8, 2, 0.99, 0.20),
            row(9, 2, 0.99, 0.25)]
    rec = recommend(rows, target_alpha=0.9)
    assert (rec.N, rec.Ntilde) == (7, 2) and rec.candidates == 3 and rec.meets_target
    assert rec.alpha == 0.95 and rec.alpha_by == "alpha_rdp" and rec.warning is None
    assert (rec.variables, rec.constraints) == (14, 28)
    assert "fewest decision variables and constraints (14 and 28" in rec.reason
    assert "alpha = 0.95 (alpha_rdp)" in rec.reason
    default = recommend(rows)  # the declared default target, 0.5: every pair reaches it
    assert (default.N, default.Ntilde) == (6, 2) and default.target_alpha == 0.5


def test_default_target_skips_the_smallest_pair_with_a_tiny_alpha() -> None:
    """Issue 29: the smallest problem certifies only alpha = 0.0387 (J <= 26 V(x0)).

    The default recommendation is not that pair; it states the bound it quotes.
    """
    rows = [row(6, 5, 0.0387, 0.1, size=(12, 20), value=10.0, cost=10.45),
            row(8, 3, 0.62, 0.1, size=(16, 60), value=10.2, cost=10.4),
            row(9, 3, 0.70, 0.1, size=(18, 66), value=10.25, cost=10.4),
            row(12, 5, 0.90, 0.1, size=(24, 50), value=10.3, cost=10.4)]
    rec = recommend(rows)
    assert (rec.N, rec.Ntilde) != (6, 5)
    assert (rec.N, rec.Ntilde) == (8, 3)  # the smallest Ntilde first, then the problem size
    assert rec.meets_target and rec.target_alpha == 0.5 and rec.warning is None
    assert rec.bound == pytest.approx(10.2 / 0.62) and rec.closed_loop_cost == 10.4
    assert rec.quoted == f"J <= V(x0)/alpha = {10.2 / 0.62:.6g} (J = 10.4)"
    result = SimpleNamespace(recommendation=rec)
    assert recommendation_line(result).startswith(f"recommendation: (N, Ntilde) = (8, 3): "
                                                  f"{rec.quoted}; the smallest Ntilde")
    assert rec.to_dict()["bound"] == rec.bound
    # under an explicit target only the pairs reaching it count
    assert (recommend(rows, 0.8).N, recommend(rows, 0.8).Ntilde) == (12, 5)


def test_no_pair_reaching_the_target_shows_the_best_alpha_with_a_warning() -> None:
    rows = [row(6, 2, 0.05, 0.1, value=2.0, cost=1.5), row(7, 2, 0.3, 0.1, value=2.0, cost=1.5),
            row(7, 3, 0.3, 0.1, value=2.0, cost=1.5)]
    rec = recommend(rows)
    assert (rec.N, rec.Ntilde) == (7, 2) and not rec.meets_target and rec.candidates == 0
    assert rec.warning.startswith("no pair reaches the target alpha >= 0.5 (J certified "
                                  "within 2x V(x0) (the default; --target-alpha sets it))")
    assert "largest certified alpha, 0.3" in rec.warning
    assert rec.bound == pytest.approx(2.0 / 0.3)


def test_solve_times_never_rank() -> None:
    """Pairs whose only difference is the measured time: the same answer whatever the times."""
    fast_first = [row(8, 2, 0.99, 0.01), row(8, 3, 0.99, 0.50), row(9, 2, 0.99, 0.001)]
    slow_first = [row(8, 2, 0.99, 0.50), row(8, 3, 0.99, 0.01), row(9, 2, 0.99, 0.001)]
    a, b = recommend(fast_first), recommend(slow_first)
    assert (a.N, a.Ntilde) == (b.N, b.Ntilde) == (8, 2)
    assert a.mean_solve_ms != b.mean_solve_ms  # reported beside, as measured
    strip = {k: v for k, v in a.to_dict().items() if k not in TIMING_FIELDS}
    assert strip == {k: v for k, v in b.to_dict().items() if k not in TIMING_FIELDS}
    assert "ms" not in a.reason


def test_Ntilde_ranks_before_constraints_and_sizeless_rows_last() -> None:
    # same N: the smaller Ntilde (the longer stretch under X1) wins over fewer constraint rows
    rows = [row(8, 3, 0.99, 0.1, size=(16, 40)), row(8, 4, 0.99, 0.1, size=(16, 36))]
    assert (recommend(rows).N, recommend(rows).Ntilde) == (8, 3)
    # the same Ntilde: the fewer constraint rows
    rows = [row(9, 3, 0.99, 0.1, size=(16, 40)), row(8, 3, 0.99, 0.1, size=(16, 44))]
    assert (recommend(rows).N, recommend(rows).Ntilde) == (9, 3)
    # rows stored without a size (an older store) rank after every sized pair of their Ntilde
    bare = dataclasses.replace(row(6, 2, 0.99, 0.1), problem_size={})
    rec = recommend([bare, row(9, 2, 0.99, 0.1)])
    assert (rec.N, rec.Ntilde) == (9, 2)
    alone = recommend([bare])
    assert alone.N == 6 and alone.variables is None and "no problem size stored" in alone.reason


def test_ties_go_to_the_smaller_Ntilde_then_N() -> None:
    rows = [row(9, 3, 0.99, 0.2), row(8, 4, 0.99, 0.2), row(8, 3, 0.99, 0.2)]
    rec = recommend(rows)
    assert (rec.N, rec.Ntilde) == (8, 3)


def test_failed_estimated_or_missing_rows_never_qualify() -> None:
    rows = [row(6, 2, 0.99, 0.01, status="infeasible"), row(7, 2, 0.99, 0.01,
                                                              cert_status="estimate"),
            row(8, 2, 0.97, 0.5)]
    rows[1] = row(7, 2, None, 0.01)
    rec = recommend(rows, target_alpha=0.95)
    assert (rec.N, rec.Ntilde) == (8, 2)
    # several states: the pair's alpha is the smallest, and every state must qualify
    multi = [row(8, 2, 0.99, 0.1, x0=1.0), row(8, 2, 0.92, 0.1, x0=2.0), row(9, 2, 0.99, 0.3)]
    assert recommend(multi, 0.95).N == 9
    assert recommend(multi, 0.9).N == 8 and recommend(multi, 0.9).alpha == 0.92


def test_no_pair_qualifies_says_why() -> None:
    rec = recommend([row(6, 2, 0.5, 0.1, status="infeasible"), row(7, 2, 0.7, 0.1,
                                                                  status="infeasible")],
                    target_alpha=0.9)
    assert rec.N is None and rec.Ntilde is None
    assert rec.reason == ("no pair has a certified alpha >= 0.9 with completed closed loops; "
                          "the largest certified alpha is 0.7 at (N, Ntilde) = (7, 2)")
    none = SweepRow(key="k", N=5, Ntilde=3, x0=(5.0,), mode="none", status="completed")
    assert "no certificates were computed" in recommend([none]).reason
    assert "no pair was evaluated" in recommend([]).reason


def test_proposition5_is_checked_when_its_horizon_is_known() -> None:
    held = recommend([row(10, 3, 0.9, 0.1, stab=6.0)])
    assert held.proposition5 is True and held.stabilizing_horizon == 6.0
    assert "Proposition 5 (eq:stabhoriz) holds: N - Ntilde + 1 = 8 >= 6" in held.reason
    below = recommend([row(6, 3, 0.9, 0.1, stab=9.0)])
    assert below.proposition5 is False and (below.N, below.Ntilde) == (6, 3)
    assert "does not hold: N - Ntilde + 1 = 4 < 9; its condition is only sufficient" in below.reason
    unknown = recommend([row(6, 3, 0.9, 0.1)])
    assert unknown.proposition5 is None and "not checked" in unknown.reason


@pytest.mark.parametrize("bad", [0.0, 1.5, -1, "high", float("nan")])
def test_target_alpha_is_validated(bad) -> None:
    with pytest.raises(ConfigError, match=r"^target_alpha: "):
        recommend([], target_alpha=bad)


def test_row_summary_and_json_round_trip() -> None:
    r = row(8, 2, 0.99, 0.2)
    again = SweepRow.from_dict(r.to_dict())
    assert again == r
    flat = r.summary()
    assert flat["alpha_rdp"] == 0.99 and flat["alpha_implicit"] == 0.495
    assert flat["alpha"] == 0.99 and flat["alpha_by"] == "alpha_rdp"
    assert flat["omega"] == 0.1 and flat["mean_solve_ms"] == 0.2 and flat["max_solve_ms"] == 0.4
    assert flat["alpha_theorem1"] is None and flat["alpha_rdp_status"] == "certified"


def _msd_recommendation() -> dict:
    result = sweep(ROOT / "examples" / "mass_spring_damper.toml", N="10:11", Ntilde="3:4",
                   mode="a-posteriori", target_alpha=0.7, workers=1)
    return {k: v for k, v in result.recommendation.to_dict().items() if k not in TIMING_FIELDS}


def test_identical_sweeps_recommend_the_same_pair_under_load() -> None:
    """Issue 18: two identical sweeps agree byte for byte (timings aside), one beside a busy CPU."""
    quiet = _msd_recommendation()
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        loaded = _msd_recommendation()
    finally:
        burner.kill()
        burner.wait()
    assert quiet["N"] is not None and quiet["candidates"] >= 2, quiet
    assert repr(quiet) == repr(loaded)
