"""The recommendation: cheapest certified pair, target alpha, Proposition 5 (eq:stabhoriz)."""

from __future__ import annotations

import pytest

from hcmpc.exceptions import ConfigError
from hcmpc.sweep import SweepRow, recommend


def row(N: int, Nt: int, alpha: float | None, mean_ms: float, *, status: str = "completed",
        stab: float | None = None, x0: float = 5.0, cert_status: str = "certified",
        omega: float | None = 0.1) -> SweepRow:
    certs = {"alpha_rdp": {"value": alpha, "status": cert_status},
             "alpha_implicit": {"value": None if alpha is None else alpha / 2,
                                "status": "certified"},
             "omega_rdp": {"value": omega, "status": "certified"}}
    return SweepRow(key=f"{N}-{Nt}-{x0}", N=N, Ntilde=Nt, x0=(x0,), mode="a-priori",
                    status=status, solve_time_ms_steady={"mean": mean_ms, "max": 2 * mean_ms},
                    certificate={"certificates": certs,
                                 "constants": {"stabilizing_horizon": stab}})


def test_cheapest_pair_meeting_the_target() -> None:
    rows = [row(6, 2, 0.80, 0.10), row(7, 2, 0.95, 0.30), row(8, 2, 0.99, 0.20),
            row(9, 2, 0.99, 0.25)]
    rec = recommend(rows, target_alpha=0.9)
    assert (rec.N, rec.Ntilde) == (8, 2) and rec.candidates == 3
    assert rec.alpha == 0.99 and rec.alpha_by == "alpha_rdp"
    assert "lowest mean solve time (0.2 ms" in rec.reason and "alpha = 0.99 (alpha_rdp)" in rec.reason
    assert (recommend(rows).N, recommend(rows).Ntilde) == (6, 2)  # any certified alpha


def test_ties_go_to_the_smaller_N_then_Ntilde() -> None:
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
    rec = recommend([row(6, 2, 0.5, 0.1), row(7, 2, 0.7, 0.1)], target_alpha=0.9)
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
