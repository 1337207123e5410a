"""hcmpc.sweep: rows equal single certifications, executors agree, resume, errors, outputs."""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import pytest

import hcmpc
from hcmpc import HCMPC
from hcmpc.cli.main import main
from hcmpc.examples import scalar
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted
from hcmpc.sweep import (
    OptionalDependencyError,
    SweepOptions,
    SweepResult,
    plot_heatmaps,
    sweep,
)

from .conftest import SCALAR, lines

#: report fields that must match ``hcmpc certify --json`` exactly (all but timings)
REPORT_FIELDS = ("N", "Ntilde", "mode", "method", "n_states", "x0", "certificates", "constants",
                 "bounds", "assumptions", "evidence", "findings", "notes", "options")


@pytest.fixture(scope="module")
def pooled() -> SweepResult:
    """A priori scalar sweep of 4 pairs (and one skipped) on a local pool of 2 processes."""
    return sweep(SCALAR, N="6:7", Ntilde="2,3,8", mode="a-priori", workers=2)


def test_the_public_entry_point(pooled: SweepResult) -> None:
    assert hcmpc.sweep is sweep
    assert pooled.executor == "process" and pooled.workers == 2
    assert [(r.N, r.Ntilde, r.status) for r in pooled.rows] == [
        (6, 2, "completed"), (6, 3, "completed"), (6, 8, "skipped"), (7, 2, "completed"),
        (7, 3, "completed"), (7, 8, "skipped")]
    assert (pooled.computed, pooled.reused, pooled.skipped, pooled.failed) == (4, 0, 2, 0)
    # computed in worker processes, not here (which of the two takes which row is up to the
    # scheduler: a worker that starts first may take both first rows)
    workers = {r.worker for r in pooled.rows if r.evaluated}
    assert 1 <= len(workers) <= 2
    assert all(not w.endswith(f":{os.getpid()}") for w in workers)


@pytest.mark.parametrize(("N", "Nt"), [(6, 2), (7, 3)])
def test_every_row_equals_a_single_hcmpc_certify(pooled: SweepResult, N: int, Nt: int,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["certify", str(SCALAR), "--N", str(N), "--Ntilde", str(Nt), "--mode",
                 "a-priori", "--json"])
    single = json.loads(capsys.readouterr().out)
    assert code == 0
    report = pooled.row(N, Nt).certificate
    assert report is not None
    for name in REPORT_FIELDS:
        assert report[name] == single[name], name
    flat = pooled.row(N, Nt).summary()
    for name, cert in single["certificates"].items():
        assert flat[name] == cert["value"] and flat[f"{name}_status"] == cert["status"]


def test_serial_rows_equal_the_pool(pooled: SweepResult) -> None:
    serial = sweep(SCALAR, N="6:7", Ntilde="2,3,8", mode="a-priori", workers=1)
    assert serial.executor == "serial"
    for a, b in zip(serial.rows, pooled.rows):
        assert (a.key, a.status, a.value_initial, a.closed_loop_cost) == (
            b.key, b.status, b.value_initial, b.closed_loop_cost)
        assert a.certificates == b.certificates


def test_each_solver_is_built_once_per_worker(pooled: SweepResult) -> None:
    per_worker = Counter((r.worker, key) for r in pooled.rows for key in r.built)
    assert per_worker and max(per_worker.values()) == 1
    assert all(key.startswith("daqp/hc/") for _, key in per_worker)


def test_skipped_and_error_rows_keep_the_others() -> None:
    result = sweep(SCALAR, N="5,9000", Ntilde="3,7", certify=False, workers=1)
    status = {(r.N, r.Ntilde): r for r in result.rows}
    assert status[(5, 3)].status == "completed"
    assert status[(5, 3)].value_initial == pytest.approx(409.8377281947)
    assert status[(5, 7)].status == "skipped" and "2 <= Ntilde <= N" in status[(5, 7)].message
    assert status[(9000, 3)].status == "error" and "HCMPC_MAX_HORIZON" in status[(9000, 3)].message
    assert result.failed == 2 and result.recommendation.N is None


def test_problem_and_controller_inputs() -> None:
    family = scalar.problem(5, 3)
    by_problem = sweep(family, N=5, Ntilde=3, x0s=[5.0], certify=False, workers=1)
    by_controller = sweep(HCMPC(family, backend="daqp"), N=[5], Ntilde=[3], x0s=5.0,
                          certify=False, workers=1)
    for result in (by_problem, by_controller):
        (row,) = result.rows
        assert row.value_initial == pytest.approx(409.8377281947, rel=1e-10)
        assert row.mode == "none" and row.certificate is None


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"N": "9:3"}, r"^N: the range '9:3' is empty"),
    ({"Ntilde": [2, "x"]}, r"^Ntilde\[1\]: expected an integer"),
    ({"workers": 0}, r"^workers: expected an integer >= 1, got 0"),
    ({"executor": "process"}, r"^executor: where the rows run is workers=K"),
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, r"^workers: the Dask cluster's own"),
    ({"scheduler": 3}, r"^scheduler: expected an address"),
    ({"mode": "posterior"}, r"^mode: expected one of 'a-priori', 'a-posteriori'"),
    ({"x0s": [7.0]}, r"^x0s: x0 = \[7.0\] lies outside X1"),
    ({"x0s": [1.0, 2.0, 3.0]}, r"^x0s: expected one state or a list of states with 1"),
    ({"target_alpha": 2.0}, r"^target_alpha: a target alpha must lie in \(0, 1\]"),
    ({"certify": "yes"}, r"^certify: expected true or false"),
    ({"out": "."}, r"^out: '.' is a directory"),
])
def test_argument_errors_name_the_argument(kwargs: dict, match: str) -> None:
    args = {"N": "6", "Ntilde": "3", "workers": 1, **kwargs}
    with pytest.raises(ConfigError, match=match):
        sweep(SCALAR, **args)


def test_options_choose_where_the_rows_run() -> None:
    grid = {"N": "6", "Ntilde": "3"}
    assert SweepOptions(**grid).kind == "serial"  # the default never starts a process pool
    assert SweepOptions(**grid).N == (6,)
    assert SweepOptions.of(workers=2, **grid).kind == "process"
    assert SweepOptions.of(scheduler="tcp://127.0.0.1:8786", **grid).kind == "dask"
    assert SweepOptions(out="rows.jsonl", **grid).out == Path("rows.jsonl")
    with pytest.raises(ConfigError, match=r"^resume: expected true or false"):
        SweepOptions.of(resume=1, **grid)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^N: a value is required"):
        SweepOptions(Ntilde="3")


def test_inputs_that_cannot_be_swept() -> None:
    with pytest.raises(ConfigError, match=r"^problem_or_config: expected a config path"):
        sweep(42, N=5, Ntilde=3)
    with pytest.raises(ConfigError, match=r"^schedule: sweep varies \(N, Ntilde\)"):
        sweep("scalar_schedule", N=5, Ntilde=3)
    with pytest.raises(ConfigError, match=r"^x0s: no initial state"):
        sweep(scalar.problem(5, 3), N=5, Ntilde=3)


def test_rerun_computes_only_the_missing_rows(tmp_path: Path) -> None:
    store = tmp_path / "rows.jsonl"
    first = sweep(SCALAR, N="5", Ntilde="2:3", certify=False, workers=1, out=store)
    assert (first.computed, first.reused) == (2, 0) and len(lines(store)) == 2
    grown = sweep(SCALAR, N="5:6,9000", Ntilde="2:3", certify=False, workers=1, out=store)
    assert (grown.computed, grown.reused) == (4, 2)  # (6, *) and the two (9000, *) errors
    again = sweep(SCALAR, N="5:6,9000", Ntilde="2:3", certify=False, workers=1, out=store)
    assert (again.computed, again.reused) == (2, 4)  # error rows are computed again
    assert [r.reused for r in again.rows] == [True, True, True, True, False, False]
    other = sweep(SCALAR, N="5", Ntilde="2:3", certify=False, workers=1, out=store,
                  overrides={"simulation": {"steps": 7}})
    assert other.computed == 2  # other settings: other rows
    fresh = sweep(SCALAR, N="5", Ntilde="2:3", certify=False, workers=1, out=store,
                  resume=False)
    assert fresh.computed == 2


def test_an_interrupt_returns_the_rows_so_far(tmp_path: Path) -> None:
    store = tmp_path / "rows.jsonl"
    seen = []

    def stop_after_two(progress) -> None:
        seen.append(progress.stage)
        if progress.stage == "row" and progress.computed == 2:
            raise KeyboardInterrupt

    with pytest.raises(Interrupted) as info:
        sweep(SCALAR, N="5:8", Ntilde="3", certify=False, workers=1, out=store,
              progress=stop_after_two)
    partial = info.value.partial
    assert isinstance(partial, SweepResult) and partial.partial
    assert partial.interrupted_by == "SIGINT" and len(partial.rows) == 2
    assert seen == ["start", "row", "row"] and len(lines(store)) == 2


def test_progress_counts_pairs_and_rows() -> None:
    seen = []
    sweep(SCALAR, N="5:6", Ntilde="3,9", x0s=[[5.0], [1.0]], certify=False, workers=1,
          progress=seen.append)
    assert [p.stage for p in seen] == ["start", "row", "row", "row", "row", "done"]
    assert (seen[0].rows_total, seen[0].pairs_total, seen[0].executor) == (4, 2, "serial")
    assert [p.pairs_done for p in seen[1:]] == [0, 1, 1, 2, 2]
    assert seen[-2].eta_s == 0.0


def test_dataframe_and_heat_maps(pooled: SweepResult, tmp_path: Path,
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    png = plot_heatmaps(pooled, tmp_path / "maps" / "sweep.png")
    data = png.read_bytes()
    assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")
    assert [p.name for p in png.parent.iterdir()] == ["sweep.png"]
    pandas = pytest.importorskip("pandas")
    frame = pooled.to_dataframe()
    assert isinstance(frame, pandas.DataFrame) and len(frame) == 6
    assert {"N", "Ntilde", "alpha_implicit", "omega_implicit", "mean_solve_ms"} <= set(frame)
    monkeypatch.setitem(__import__("sys").modules, "pandas", None)
    with pytest.raises(OptionalDependencyError, match=r"pip install 'hcmpc\[pandas\]'"):
        pooled.to_dataframe()
