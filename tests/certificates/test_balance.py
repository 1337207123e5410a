"""Balanced work units (issue 31, item 4): two phases sized by counts, the same certificates.

``unit_cells = K``: exploration units of at most ``K`` cells that hand the rest of their
part on, then bounding units over their cells (the cells passed as data) with the part's
best vertex ratio as seed, then passes that share the unused simplex budget among the
units that left a side unproven. The cells are those of one unit per group, the proven
bounds stay within the tolerance, and every executor gives the same report.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from independent import Case, build_problem

from hcmpc import HCMPC
from hcmpc.certificates import ExecutionOptions, certify
from hcmpc.certificates.bounds import balance, units
from hcmpc.certificates.evidence.checkpoint import UnitRecordCheck
from hcmpc.exceptions import ConfigError

#: a 3-D instance of 293 cells (about 2 s serially) whose balanced units need a second pass
CASE = Case(5, 3, 1, 6, 2, "cis")
K = 16
CERTS = ("alpha_rdp", "alpha_implicit", "omega_rdp", "omega_implicit")


def signature(report) -> dict:
    out: dict = {"cells": report.evidence_details["cells"],
                 "units": report.evidence_details["units"]}
    for name, c in report.certificates.items():
        state = None if c.witness_state is None else np.asarray(c.witness_state).tolist()
        out[name] = (c.status, c.value, c.witness_value, state, c.gap, c.reason)
    return out


@pytest.fixture(scope="module")
def problem():
    return build_problem(CASE)


@pytest.fixture(scope="module")
def whole(problem):
    return certify(HCMPC(problem), simulate=False)


@pytest.fixture(scope="module")
def balanced(problem):
    return certify(HCMPC(problem), simulate=False, unit_cells=K)


def test_balanced_units_cover_the_same_cells_and_certify_the_same(whole, balanced) -> None:
    ev = balanced.evidence_details
    assert ev["cells"] == whole.evidence_details["cells"]
    assert ev["units"] > 4 * whole.evidence_details["units"]  # many small units
    assert ev["units_done"] == ev["units"]
    assert any("r" in k for k in ev["unit_cpu_s"])  # a second pass ran
    tol = ev["tolerance"] + 1e-9
    for name in CERTS:
        a, b = whole[name], balanced[name]
        assert a.status == b.status, name
        # never weaker than one unit per group, never beyond the attained value: on this
        # instance the unsplit run leaves omega_implicit's side open within its budget
        # (0, by construction) and the balanced passes prove 3.837e-5 (attained 3.937e-5)
        assert b.value >= a.value - tol, name
        assert b.value <= b.witness_value + tol and b.witness_value == pytest.approx(
            a.witness_value, rel=1e-9, abs=tol), name
    assert balanced["alpha_implicit"].value == pytest.approx(whole["alpha_implicit"].value,
                                                             abs=tol)


def test_every_unit_has_its_cpu_seconds_and_its_predecessors(balanced) -> None:
    times = balanced.evidence_details["unit_cpu_s"]
    assert all(t >= 0.0 for t in times.values())
    deps = balance.dependencies(list(times))
    roots = [k for k, before in deps.items() if not before]
    assert sorted(roots) == sorted(k for k in times if k.endswith("e0"))
    for key, before in deps.items():
        assert all(b in times for b in before)
        if "b" in key:  # a bounding unit waits for every exploration unit of its part
            part = key.split("e", 1)[0]
            assert before and all(b.startswith(part) for b in before)


def test_a_process_pool_and_dask_give_the_same_balanced_report(problem, balanced) -> None:
    pooled = certify(HCMPC(problem), simulate=False, unit_cells=K,
                     execution=ExecutionOptions(workers=2))
    assert signature(pooled) == signature(balanced)
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0",
                                  worker_dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster) as client:
        on_dask = certify(HCMPC(problem), simulate=False, unit_cells=K,
                          execution=ExecutionOptions(scheduler=client))
    assert signature(on_dask) == signature(balanced)


def test_resume_computes_only_the_exploration_again(problem, balanced, tmp_path: Path,
                                                    count_units) -> None:
    ckpt = tmp_path / "balanced.ckpt"
    first = certify(HCMPC(problem), simulate=False, unit_cells=K,
                    execution=ExecutionOptions(checkpoint=ckpt))
    assert signature(first) == signature(balanced)
    stored = [json.loads(line)["key"] for line in ckpt.read_text().splitlines()
              if '"key"' in line]
    assert stored and all("b" in k for k in stored)  # the bounding units only
    ran = count_units()
    again = certify(HCMPC(problem), simulate=False, unit_cells=K,
                    execution=ExecutionOptions(checkpoint=ckpt))
    assert signature(again) == signature(balanced)
    assert ran and all("b" not in k for k in ran)  # no bounding unit computed again


def test_an_edited_bounding_record_is_computed_again(problem, balanced, tmp_path: Path,
                                                     count_units) -> None:
    ckpt = tmp_path / "edited.ckpt"
    certify(HCMPC(problem), simulate=False, unit_cells=K,
            execution=ExecutionOptions(checkpoint=ckpt))
    lines = ckpt.read_text().splitlines()
    i = next(i for i, line in enumerate(lines) if '"implicit_alpha"' in line)
    record = json.loads(lines[i])
    record["sides"]["implicit_alpha"]["sup"] = [0.5, 0.5, None, True, 1]
    lines[i] = json.dumps(record)
    ckpt.write_text("\n".join(lines) + "\n")
    ran = count_units()
    again = certify(HCMPC(problem), simulate=False, unit_cells=K,
                    execution=ExecutionOptions(checkpoint=ckpt))
    assert signature(again) == signature(balanced)
    assert record["key"] in ran


def test_record_keys_are_those_of_the_mode(problem) -> None:
    from hcmpc.certificates.evidence.global_ import GlobalBudget, _context
    from hcmpc.certificates.formulas.ratios import ratio_set

    ratios = ratio_set(problem.N, problem.Ntilde)
    flat = _context(problem, ratios, GlobalBudget(), 0.0)
    fine = _context(problem, ratios, GlobalBudget(unit_cells=3), 0.0)
    assert flat.key != fine.key
    assert flat.unit_of("g0p0") is not None and flat.unit_of("g0p0e0b0") is None
    assert fine.unit_of("g0p0") is None
    assert fine.unit_of("g0p0e0.3.1b2r0r3").kind == units.BOUND
    for bad in ("g0p0e0", "g99p0e0b0", "g0p1e0b0", "g0p0e1b0", "g0p0e0b0r0r0r0r0r0", "g0p0e0b0r4", "g0p0e0b0r", 7, None):
        assert fine.unit_of(bad) is None, bad
    assert UnitRecordCheck(fine, ratios)({"key": "g0p0e0.1", "status": "done"}) == \
        "not a work unit of this certification"


def test_a_bounding_seed_is_a_witness_not_a_bound() -> None:
    """A seed above every vertex becomes the witness; the proven bound covers the simplices."""
    from hcmpc.certificates.bounds.bernstein import bound_inf, bound_sup

    rng = np.random.default_rng(3)
    Z = np.concatenate([rng.uniform(-1, 1, (6, 3, 2)), np.ones((6, 3, 1))], axis=2)
    A = rng.normal(size=(6, 3, 3))
    P1 = A + np.swapaxes(A, 1, 2)
    P2 = np.broadcast_to(np.eye(3) * 2.0, (6, 3, 3)).copy()
    plain = bound_sup(Z, P1, P2, 1e-6, 200_000)
    seeded = bound_sup(Z, P1, P2, 1e-6, 200_000, seed=(plain.witness_value + 0.5, np.zeros(2)))
    assert seeded.witness_value == plain.witness_value + 0.5 and seeded.proven
    assert seeded.value >= plain.witness_value  # still a bound of the ratio on the simplices
    low = bound_inf(Z, P1, P2, 1e-6, 200_000, seed=(-1e9, np.ones(2)))
    assert low.witness_value == -1e9 and low.value <= bound_inf(Z, P1, P2, 1e-6,
                                                                 200_000).witness_value


def test_the_dag_makespan_waits_for_every_predecessor() -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from certify_units import dag_makespan

    times = {"a": 1.0, "a.0": 2.0, "a.1": 1.0, "ab0": 3.0, "ab1": 1.0}
    parents = {"a.0": ["a"], "a.1": ["a"], "ab0": ["a", "a.0", "a.1"],
               "ab1": ["a", "a.0", "a.1"]}
    assert dag_makespan(times, parents, 1) == 8.0
    assert dag_makespan(times, parents, 2) == 6.0  # 1, then 2 || 1, then 3 || 1
    assert dag_makespan(times, {}, 8) == 3.0


def test_unit_cells_is_a_setting() -> None:
    from hcmpc.settings.certify import CertifyOptions

    assert CertifyOptions().unit_cells == 0
    with pytest.raises(ConfigError, match="unit_cells"):
        CertifyOptions(unit_cells=-1)


def test_the_cli_flag_and_the_toml_key_give_balanced_units(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    from hcmpc.cli.main import main

    args = ["certify", "mass_spring_damper", "--mode", "a-priori", "--N", "3", "--Ntilde", "2",
            "--steps", "1", "--json"]
    assert main([*args, "--checkpoint", str(tmp_path / "a.ckpt")]) == 0
    whole = json.loads(capsys.readouterr().out)
    assert main([*args, "--checkpoint", str(tmp_path / "b.ckpt"), "--unit-cells", "1"]) == 0
    fine = json.loads(capsys.readouterr().out)
    assert fine["evidence"]["units"] > whole["evidence"]["units"]
    assert fine["evidence"]["cells"] == whole["evidence"]["cells"]
    assert {k: v["status"] for k, v in fine["certificates"].items()} == \
        {k: v["status"] for k, v in whole["certificates"].items()}
    try:
        code = main([*args, "--unit-cells", "-1"])
    except SystemExit as err:  # refused by the parser
        code = err.code
    assert code == 2
    assert "unit-cells" in capsys.readouterr().err


@pytest.mark.parametrize("case", __import__("test_global_crosscheck").CI_CASES,
                         ids=lambda c: getattr(c, "label", None))
def test_the_crosscheck_cases_certify_the_same_balanced(case) -> None:
    """The fast cross-check set: balanced units certify what one unit per group does."""
    from independent import certified_case

    problem, _, whole = certified_case(case)
    fine = certify(HCMPC(problem), simulate=False, unit_cells=2)
    assert fine.evidence_details["cells"] == whole.evidence_details["cells"]
    tol = whole.evidence_details["tolerance"] + 1e-9
    for name, a in whole.certificates.items():
        b = fine[name]
        assert b.status == a.status, name
        if a.status == "certified" and a.value is not None:
            assert a.value - tol <= b.value <= max(a.value, b.witness_value) + tol, name


@pytest.mark.parametrize("sizes", [[0], [0, 3, 0], [200, 1, 1], [1] * 300, []])
def test_chunks_and_runs_keep_every_cell_in_order(sizes: list[int]) -> None:
    """A cell without simplices (none away from the origin) first, or cells above the cap."""
    from types import SimpleNamespace

    cells = tuple(SimpleNamespace(simplices=lambda n=n: [None] * n, n=n) for n in sizes)
    chunks = balance._chunks(cells, 4)
    assert [c for chunk in chunks for c in chunk] == list(cells)
    cap = balance.SIMPLICES_PER_CELL * 4
    assert all(len(chunk) == 1 or sum(c.n for c in chunk) <= cap for chunk in chunks)
    runs = balance._runs(cells, balance.RETRY_SPLIT)
    assert [c for run, _ in runs for c in run] == list(cells)
    assert len(runs) <= balance.RETRY_SPLIT and sum(n for _, n in runs) == sum(sizes)


def test_a_side_open_once_its_budget_is_used_gets_a_whole_budget_per_unit() -> None:
    """The last pass: a side one unit per part proves is not left open for want of budget."""
    from types import SimpleNamespace

    from hcmpc.certificates.bounds.bernstein import SideBound

    cells = tuple(SimpleNamespace(simplices=lambda: [None] * 5) for _ in range(8))
    ctx = SimpleNamespace(max_simplices=1000)
    open_side = SideBound(np.inf, 0.5, np.zeros(2), False, 600)
    done = SideBound(0.7, 0.7 - 1e-7, np.ones(2), True, 10)
    latest = [(units.Unit(f"g0p0e0b{i}", 0, 0, units.BOUND, leaves=cells),
               units.UnitResult(f"g0p0e0b{i}", units.DONE,
                                {"rdp": {"inf": open_side if i else done}}))
              for i in range(3)]
    early = balance.second_pass(ctx, latest, {("rdp", "inf"): 400})
    assert {u.key for u in early} == {f"g0p0e0b{i}r{j}" for i in (1, 2) for j in range(4)}
    assert all(u.only == {("rdp", "inf"): 300} for u in early)  # (1000 - 400) / 2 each
    last = balance.second_pass(ctx, latest, {("rdp", "inf"): 1200})
    assert [u.key for u in last] == ["g0p0e0b1r0", "g0p0e0b2r0"]  # unsplit
    assert all(u.only == {("rdp", "inf"): 1000} and len(u.leaves) == 8 for u in last)
    assert all(u.seeds["rdp"]["inf"][0] == 0.5 for u in last)  # the best witness so far


def test_interrupted_in_the_bounding_phase_keeps_what_is_done_and_resumes(
        problem, balanced, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hcmpc.interrupts import Interrupted

    ckpt = tmp_path / "stopped.ckpt"
    real = units.run_unit
    bounded: list[str] = []

    def stop_in_the_bounding(ctx, unit):
        if unit.kind == units.BOUND:
            bounded.append(unit.key)
            if len(bounded) > 20:
                raise KeyboardInterrupt
        return real(ctx, unit)

    monkeypatch.setattr(units, "run_unit", stop_in_the_bounding)
    with pytest.raises(Interrupted) as info:
        certify(HCMPC(problem), simulate=False, unit_cells=K,
                execution=ExecutionOptions(checkpoint=ckpt))
    partial = info.value.partial
    assert partial.evidence_details["interrupted_by"] == "SIGINT"
    assert all(c.status != "certified" or c.reason.startswith("omega >= 0 holds")
               for c in partial.certificates.values())
    stored = [line for line in ckpt.read_text().splitlines() if '"key"' in line]
    assert len(stored) == 20  # the bounding units done are kept
    monkeypatch.setattr(units, "run_unit", real)
    resumed = certify(HCMPC(problem), simulate=False, unit_cells=K,
                      execution=ExecutionOptions(checkpoint=ckpt))
    assert signature(resumed) == signature(balanced)
