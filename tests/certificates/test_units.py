"""The global method as work units (issue 22 items 1-2): executors, exact merge, anytime, resume.

Every run must give the same certificates (values, witnesses, reasons) whatever runs the
units: this process, a local pool of 2 processes, or a Dask cluster of 2 workers.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from independent import Case, build_problem

from hcmpc import HCMPC
from hcmpc.certificates import ExecutionOptions, certify
from hcmpc.certificates.bounds import units
from hcmpc.certificates.bounds import units as execution
from hcmpc.certificates.bounds.bernstein import SideBound
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import Interrupted

#: a small 2-D instance (about 1 s serially); split = 1 gives 2 parts, so 2 units per group
CASE = Case(7, 2, 1, 4, 2, "cis")


def signature(report) -> dict:
    """What must not depend on the executor: every certificate, constant and cell count."""
    out: dict = {"cells": report.evidence_details["cells"],
                 "units": report.evidence_details["units"],
                 "constants": {k: v for k, v in report.constants.items() if v is not None}}
    for name, c in report.certificates.items():
        state = None if c.witness_state is None else np.asarray(c.witness_state).tolist()
        out[name] = (c.status, c.value, c.witness_value, state, c.gap, c.reason)
    return out


@pytest.fixture(scope="module")
def problem():
    return build_problem(CASE)


@pytest.fixture(scope="module")
def serial(problem):
    return certify(HCMPC(problem), simulate=False, split=1)


def test_a_process_pool_gives_the_same_report(problem, serial):
    pooled = certify(HCMPC(problem), simulate=False, split=1, execution=ExecutionOptions(workers=2))
    assert pooled.evidence_details["executor"] == "process"
    assert signature(pooled) == signature(serial)


def test_a_dask_cluster_gives_the_same_report(problem, serial):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0",
                                  worker_dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster) as client:
        report = certify(HCMPC(problem), simulate=False, split=1,
                         execution=ExecutionOptions(scheduler=client))
    assert report.evidence_details["executor"] == "dask"
    assert signature(report) == signature(serial)


def test_split_units_cover_x1_and_stay_proven(problem, serial):
    whole = certify(HCMPC(problem), simulate=False)
    assert serial.evidence_details["units"] == 2 * whole.evidence_details["units"]
    for name in ("alpha_rdp", "alpha_implicit", "omega_implicit"):
        a, b = whole[name], serial[name]
        assert a.status == b.status == "certified"
        assert abs(a.value - b.value) <= 2e-6  # both within the tolerance of the true value


def test_merge_is_the_extreme_bound_with_the_best_witness():
    a = SideBound(2.0, 1.9999995, np.array([1.0]), True, 3)
    b = SideBound(2.5, 2.4999996, np.array([2.0]), True, 4)
    merged = units.merge_sides([a, b], "sup")
    assert (merged.value, merged.witness_value, merged.simplices) == (2.5, 2.4999996, 7)
    assert merged.witness_state.tolist() == [2.0] and merged.proven
    low = units.merge_sides([a, b], "inf")
    assert (low.value, low.witness_value) == (2.0, 1.9999995)


def test_unit_results_survive_json_bit_for_bit():
    r = units.UnitResult("g0p1", units.DONE,
                         {"rdp": {"inf": SideBound(0.1 + 0.2, 1 / 3, np.array([np.pi, -1e-300]),
                                                   True, 5)}}, 4, 9, 1, 5, 0.25)
    back = units.UnitResult.from_json(r.to_json())
    s, t = r.sides["rdp"]["inf"], back.sides["rdp"]["inf"]
    assert (t.value, t.witness_value, t.proven) == (s.value, s.witness_value, s.proven)
    assert t.witness_state.tolist() == s.witness_state.tolist()


def test_interrupted_then_resumed_gives_the_same_report(problem, serial, tmp_path, monkeypatch):
    ckpt = tmp_path / "certify.ckpt"
    real = units.run_unit
    calls = {"n": 0}

    def stop_halfway(ctx, unit):
        calls["n"] += 1
        if calls["n"] > serial.evidence_details["units"] // 2:
            raise KeyboardInterrupt
        return real(ctx, unit)

    monkeypatch.setattr(execution, "run_unit", stop_halfway)
    with pytest.raises(Interrupted) as info:
        certify(HCMPC(problem), simulate=False, split=1, execution=ExecutionOptions(checkpoint=ckpt))
    partial = info.value.partial
    details = partial.evidence_details
    assert details["interrupted_by"] == "SIGINT" and 0 < details["units_done"] < details["units"]
    unfinished = [c for c in partial.certificates.values()  # (omega >= 0 needs no evidence)
                  if "not proven within the budget" in (c.reason or "")
                  and not c.reason.startswith("omega >= 0 holds by construction")]
    assert unfinished and all(c.status != "certified" for c in unfinished)
    # a group whose units all finished is proven over X1; the others are not
    sides = [s for e in partial.evidence.ratios.values() for s in (e.inf, e.sup)]
    assert all(not s.proven for s in sides if "not proven within the budget" in s.reason)
    monkeypatch.setattr(execution, "run_unit", real)
    resumed = certify(HCMPC(problem), simulate=False, split=1,
                      execution=ExecutionOptions(checkpoint=ckpt, resume=True))
    assert signature(resumed) == signature(serial)


def test_a_checkpoint_of_other_data_is_kept_not_reused(problem, tmp_path):
    ckpt = tmp_path / "certify.ckpt"
    certify(HCMPC(problem), simulate=False, execution=ExecutionOptions(checkpoint=ckpt))
    before = ckpt.read_text()
    other = certify(HCMPC(problem), simulate=False, tolerance=1e-5,
                    execution=ExecutionOptions(checkpoint=ckpt, resume=True))
    assert other.evidence_details["units_done"] == other.evidence_details["units"]
    assert ckpt.read_text().startswith(before)  # appended to, never truncated


def test_a_time_limit_reports_what_is_not_proven(problem):
    report = certify(HCMPC(problem), simulate=False, time_limit=1e-9)
    alpha = report["alpha_implicit"]
    assert alpha.status != "certified"
    assert "not proven within the budget" in alpha.reason
    assert report.evidence_details["units_done"] < report.evidence_details["units"]


def test_execution_settings_are_validated():
    with pytest.raises(ConfigError, match="resume"):
        ExecutionOptions(resume=1)
    with pytest.raises(ConfigError, match="workers"):
        ExecutionOptions(workers=0)


def test_a_unit_that_raises_is_a_failed_unit_in_process_too(problem, monkeypatch):
    def broken(*args, **kwargs):
        raise ValueError("cddlib gave up")

    monkeypatch.setattr(units, "explore", broken)
    report = certify(HCMPC(problem), simulate=False)
    alpha = report["alpha_implicit"]
    assert alpha.status == "not applicable"
    assert "the partition of X1 failed: ValueError: cddlib gave up" in alpha.reason


def test_an_unbounded_side_survives_the_checkpoint(tmp_path):
    """A side the budget left unbounded (value inf) is written and read back (issue 31)."""
    r = units.UnitResult("g0p0", units.DONE,
                         {"rdp": {"inf": SideBound(-np.inf, -0.5, None, False, 7)}}, 1, 1, 0, 7, 0.1)
    import json

    back = units.UnitResult.from_json(json.loads(json.dumps(r.to_json(), allow_nan=False)))
    assert back.sides["rdp"]["inf"].value == -np.inf and not back.sides["rdp"]["inf"].proven


def test_cuts_beyond_the_coordinates_cover_x1_with_cones_of_the_origin():
    """``split > nx`` adds the hyperplanes x_i = +-x_j: the parts tile X1 (issue 31 item 4)."""
    H0 = np.vstack([np.eye(3), -np.eye(3)])
    h0 = np.array([1.0, 2.0, 1.5, 1.0, 0.5, 1.0])
    old = units.parts_of(H0, h0, 3)
    assert len(old) == 8
    parts = units.parts_of(H0, h0, 9)
    assert len(parts) > 8
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, size=(4000, 3))
    x = x[np.all(x @ H0.T <= h0, axis=1)]
    inside = np.array([[np.all(x_ @ H.T <= h + 1e-12) for H, h in parts] for x_ in x])
    assert np.all(inside.sum(axis=1) >= 1)  # a cover
    assert np.mean(inside.sum(axis=1) == 1) > 0.99  # overlapping only on the cuts
    for H, h in parts:
        assert np.all(h[H0.shape[0]:] == 0.0)  # every cut through the origin
    with pytest.raises(ValueError, match="at most 9"):
        units.parts_of(H0, h0, 10)


def test_a_fan_split_gives_the_same_certificates(problem, serial):
    fan = certify(HCMPC(problem), simulate=False, split=4)
    assert fan.evidence_details["units"] > serial.evidence_details["units"]
    for name in ("alpha_rdp", "alpha_implicit", "omega_implicit"):
        a, b = serial[name], fan[name]
        assert a.status == b.status == "certified"
        assert abs(a.value - b.value) <= 2e-6
