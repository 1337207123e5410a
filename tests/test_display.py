"""``print(result)`` and the notebook table of closed-loop results (hcmpc._display)."""

from __future__ import annotations

from hcmpc import HCMPC, simulate
from hcmpc._display import fmt, html_table, text_table
from hcmpc.examples import scalar


def test_closed_loop_prints_a_multi_line_summary_and_a_table():
    run = simulate(HCMPC(scalar.problem(6, 3)), [5.0], steps=200)
    text = str(run)
    assert text == run.summary() and len(text.splitlines()) >= 6
    assert "array(" not in text and len(text) < 2000  # not the dataclass repr of every array
    assert f"{run.closed_loop_cost:.10g}" in text and "complete" in text
    html = run._repr_html_()
    assert html.startswith("<table>") and "<th>quantity</th>" in html and "J (closed-loop" in html


def test_truncated_closed_loop_says_J_is_a_lower_estimate():
    run = simulate(HCMPC(scalar.problem(6, 3)), [5.0], steps=5)
    assert run.truncated
    line = next(ln for ln in str(run).splitlines() if "J (closed-loop cost)" in ln)
    assert "truncated" in line and "a lower estimate of the infinite-horizon J" in line


def test_tables_and_numbers():
    assert text_table(["a", "bb"], [["1", "2"], ["333", "4"]]) == ["  a  bb", "  1   2",
                                                                  "333   4"]
    assert "<td>&lt;x&gt;</td>" in html_table("c", ["h"], [["<x>"]])
    assert fmt(None) == fmt(float("nan")) == "n/a" and fmt(1 / 3, 3) == "0.333"
