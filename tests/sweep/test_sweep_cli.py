"""``hcmpc sweep``: the --json shape, outputs, flags, help texts and errors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from hcmpc.cli.main import build_parser
from hcmpc.execution import scheduler as runner

from .conftest import SCALAR, lines

#: keys every entry of "pairs" has (the issue's shape, and the closed-loop columns)
PAIR_KEYS = {"N", "Ntilde", "x0", "status", "alpha_implicit", "omega_implicit", "alpha_theorem1",
             "omega_theorem2", "alpha_rdp", "alpha", "alpha_by", "omega", "mean_solve_ms",
             "max_solve_ms", "value_initial", "closed_loop_cost", "raw_status",
             "stabilizing_horizon"}


def test_json_shape(cli) -> None:
    run = cli("sweep", str(SCALAR), "--N", "6:7", "--Ntilde", "2:3", "--mode", "a-priori",
              "--workers", "2", "--target-alpha", "0.9", "--json")
    assert run.code == 0, run.err
    data = run.json
    assert [(p["N"], p["Ntilde"]) for p in data["pairs"]] == [(6, 2), (6, 3), (7, 2), (7, 3)]
    for pair in data["pairs"]:
        assert PAIR_KEYS <= set(pair)
        assert pair["status"] == "completed" and pair["alpha_implicit_status"] == "certified"
        assert pair["alpha_theorem1"] is None and pair["alpha_theorem1_status"] == "not applicable"
        assert pair["mean_solve_ms"] > 0
        assert pair["mean_step_ms"] >= pair["mean_solve_ms"]  # the whole step, solve included
        assert pair["max_step_ms"] >= pair["max_solve_ms"]
    rec = data["recommendation"]
    assert {"N", "Ntilde", "reason"} <= set(rec) and rec["N"] == 7 and rec["alpha"] >= 0.9
    assert "certified alpha >= 0.9" in rec["reason"]
    chosen = next(p for p in data["pairs"] if (p["N"], p["Ntilde"]) == (rec["N"], rec["Ntilde"]))
    assert rec["bound"] == pytest.approx(chosen["value_initial"] / chosen["alpha"])  # eq:clbd
    assert rec["closed_loop_cost"] == chosen["closed_loop_cost"] <= rec["bound"]
    assert rec["meets_target"] is True and rec["warning"] is None and rec["target_alpha"] == 0.9
    assert data["partial"] is False and data["computed"] == 4 and "rows" not in data
    assert "hcmpc: sweep: 4 rows to compute (4 pairs) on 2 worker processes" in run.err


def test_out_json_document_and_its_row_store(cli, tmp_path: Path) -> None:
    out = tmp_path / "work" / "sweep.json"
    run = cli("sweep", "scalar", "--N", "5,6", "--Ntilde", "3", "--no-certify", "--workers", "1",
              "--out", str(out), "--plot", "maps.png")
    assert run.code == 0, run.err
    data = json.loads(out.read_text())
    assert [r["status"] for r in data["rows"]] == ["completed", "completed"]
    assert data["rows"][0]["value_initial"] == pytest.approx(409.8377281947)
    assert data["pairs"][0]["mean_solve_ms"] > 0 and data["certificates"] == "skipped (--no-certify)"
    assert len(lines(out.with_name("sweep.json.rows.jsonl"))) == 2
    assert Path("maps.png").read_bytes().startswith(b"\x89PNG")
    table = run.out.splitlines()
    assert table[0].split()[:4] == ["N", "Ntilde", "status", "V(x0)"]
    assert table[-1].startswith("recommendation: none: no certificates were computed")
    again = cli("sweep", "scalar", "--N", "5,6", "--Ntilde", "3", "--no-certify", "--workers", "1",
                "--out", str(out), "--json")
    assert again.json["reused"] == 2 and again.json["computed"] == 0
    assert "2 of 2 rows already in" in again.err


def test_several_states_and_a_grid_of_states(cli) -> None:
    run = cli("sweep", "scalar", "--N", "6", "--Ntilde", "3", "--x0", "5", "--x0", "-2.5",
              "--mode", "a-posteriori", "--workers", "1", "--json")
    assert run.code == 0, run.err
    assert [p["x0"] for p in run.json["pairs"]] == [[5.0], [-2.5]]
    assert all(p["alpha_implicit_status"] == "certified" for p in run.json["pairs"])
    grid = cli("sweep", "scalar", "--N", "6", "--Ntilde", "3", "--x0-grid", "3", "--no-certify",
               "--workers", "1")
    assert grid.code == 0, grid.err
    assert grid.out.splitlines()[0].split()[:3] == ["N", "Ntilde", "x0"]
    assert len(grid.out.splitlines()) == 1 + 3 + 3  # head, rows, times, certificates, answer


@pytest.mark.parametrize(("args", "message"), [
    (["--N", "9:3", "--Ntilde", "3"], "hcmpc: error: --N: the range '9:3' is empty"),
    (["--N", "6", "--Ntilde", "3", "--workers", "0"],
     "hcmpc: error: --workers: expected an integer >= 1, got 0"),
    (["--N", "6", "--Ntilde", "3", "--target-alpha", "1.5"],
     "hcmpc: error: --target-alpha: a target alpha must lie in (0, 1]"),
    (["--N", "6", "--Ntilde", "3", "--x0", "9"], "hcmpc: error: --x0: x0 = [9.0] lies outside X1"),
    (["--N", "6", "--Ntilde", "3", "--x0", "1,2"],
     "hcmpc: error: --x0: expected one state or a list of states with 1 entries"),
    (["--N", "6", "--Ntilde", "3", "--x0-grid", "0"],
     "hcmpc: error: --x0-grid: expected a positive integer"),
    (["--N", "6", "--Ntilde", "3", "--mode", "a-posteriori", "--out", "notes.jsonl"],
     "hcmpc: error: --out: 'notes.jsonl' is not a file of sweep rows"),
])
def test_errors_name_the_flag(cli, args: list[str], message: str) -> None:
    Path("notes.jsonl").write_text("not rows\nat all\n")
    run = cli("sweep", "scalar", *args)
    assert run.code == 2
    (line,) = [ln for ln in run.err.splitlines() if ln.startswith("hcmpc: error")]
    assert line.startswith(message), line


NON_INVARIANT = """
[model]
kind = "linear"
A = [[1.0, 0.2], [0.0, 1.0]]
B = [[0.02], [0.2]]
[cost]
Q = [10.0, 10.0]
R = [1.0]
[inputs]
lower = [-2.0]
upper = [2.0]
[sets.X1]
lower = [-1.0, -2.0]
upper = [1.0, 2.0]
[sets.X2]
lower = [-3.0, -3.0]
upper = [3.0, 3.0]
[horizon]
N = 4
Ntilde = 2
[simulation]
x0 = [-0.8, 0.5]
steps = 20
"""


def test_an_invalid_flag_is_the_only_line_before_the_X1_warning(cli) -> None:
    """Issue 29: ``--workers 0`` printed the X1 invariance warning before its error."""
    Path("box.toml").write_text(NON_INVARIANT)
    run = cli("sweep", "box.toml", "--N", "5", "--Ntilde", "3", "--workers", "0")
    assert run.code == 2
    assert run.err == "hcmpc: error: --workers: expected an integer >= 1, got 0\n"
    valid = cli("sweep", "box.toml", "--N", "5", "--Ntilde", "3", "--no-certify")
    assert "X1 is not control invariant" in valid.err  # the warning itself is still printed


def test_an_unreachable_scheduler_is_one_error_line(cli, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 2)
    run = cli("sweep", "scalar", "--N", "6", "--Ntilde", "3", "--no-certify", "--scheduler",
              "tcp://127.0.0.1:9")
    assert run.code == 2
    line = run.err.strip().splitlines()[-1]
    assert line.startswith("hcmpc: error: --scheduler: cannot connect to the Dask scheduler at "
                           "'tcp://127.0.0.1:9'") and "dask scheduler" in line


def test_every_option_has_help_text() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sweep = sub.choices["sweep"]
    options = [a for a in sweep._actions if a.option_strings and a.dest != "help"]
    assert {"--N", "--Ntilde", "--x0", "--x0-grid", "--mode", "--target-alpha", "--workers",
            "--scheduler", "--out", "--plot", "--json"} <= {s for a in options
                                                             for s in a.option_strings}
    for action in options + [a for a in sweep._actions if not a.option_strings]:
        assert action.help and action.help.strip(), action.option_strings or action.dest


def test_sweep_takes_the_certify_flags_and_rows_carry_the_sigma_chosen(cli) -> None:
    run = cli("sweep", "scalar", "--N", "6", "--Ntilde", "3", "--sigma", "auto",
              "--tolerance", "1e-5", "--no-baseline", "--workers", "1", "--out", "s.json",
              "--json")
    assert run.code == 0, run.err
    (pair,) = run.json["pairs"]
    assert len(pair["sigma"]) == 4 and all(0.0 < s < 1.0 for s in pair["sigma"])
    (row,) = json.loads(Path("s.json").read_text())["rows"]
    options = row["certificate"]["options"]
    assert (options["sigma"], options["tolerance"], options["baseline"]) == ("auto", 1e-5, False)
    assert pair["sigma"] == [row["certificate"]["constants"][f"sigma{i}"] for i in range(1, 5)]
    assert "alpha_lcss" not in row["certificate"]["certificates"]  # --no-baseline


def test_a_bad_certify_flag_of_sweep_is_named(cli) -> None:
    run = cli("sweep", "scalar", "--N", "6", "--Ntilde", "3", "--sigma", "0.5,2,0.5,0.5")
    assert run.code == 2
    assert run.err.strip().splitlines()[-1] == ("hcmpc: error: --sigma[1]: decay rates must lie "
                                                "in (0, 1), got 2.0")


#: row fields that differ between two runs of the same rows (timings, the worker)
VOLATILE = {"elapsed_s", "worker", "solve_time_ms", "solve_time_ms_steady", "step_time_ms",
            "built"}


def test_python_out_and_cli_out_leave_the_same_files(cli, tmp_path: Path) -> None:
    from hcmpc.sweep import sweep

    (tmp_path / "py").mkdir()
    common = {"N": "5,6", "Ntilde": "3", "workers": 1}
    sweep("scalar", **common, certify=False, out=tmp_path / "py" / "s.json")
    run = cli("sweep", "scalar", "--N", "5,6", "--Ntilde", "3", "--workers", "1",
              "--no-certify", "--out", str(tmp_path / "cli" / "s.json"))
    assert run.code == 0, run.err
    names = {d: sorted(p.name for p in (tmp_path / d).iterdir()) for d in ("py", "cli")}
    assert names["py"] == names["cli"] == ["s.json", "s.json.rows.jsonl"]
    py, cl = (json.loads((tmp_path / d / "s.json").read_text()) for d in ("py", "cli"))
    assert set(py) == set(cl) and py["spec"] == cl["spec"] and py["certificates"] == \
        cl["certificates"]
    for a, b in zip(py["rows"], cl["rows"], strict=True):
        assert {k: v for k, v in a.items() if k not in VOLATILE} == \
            {k: v for k, v in b.items() if k not in VOLATILE}
    stores = [lines(tmp_path / d / "s.json.rows.jsonl") for d in ("py", "cli")]
    assert [len(s) for s in stores] == [2, 2]
    again = sweep("scalar", **common, certify=False, out=tmp_path / "cli" / "s.json")
    assert again.reused == 2 and again.computed == 0  # Python reuses the CLI's rows
