"""A sweep on a Dask cluster gets the same rows as the local pool (skipped without dask)."""

from __future__ import annotations

import logging
from collections import Counter
from pathlib import Path

import pytest

from hcmpc.sweep import sweep

from .conftest import SCALAR, lines

distributed = pytest.importorskip("distributed")

GRID = {"N": "6:7", "Ntilde": "2,3,9", "mode": "a-priori"}


@pytest.fixture(scope="module")
def cluster():
    """An in-process LocalCluster: two single-threaded workers (inproc://), HTTP on loopback."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0",
                                  worker_dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR) as local:
        yield local


def test_dask_rows_equal_the_local_pool(cluster, tmp_path: Path) -> None:
    local = sweep(SCALAR, **GRID, workers=2)
    with distributed.Client(cluster) as client:
        on_dask = sweep(SCALAR, **GRID, scheduler=client, out=tmp_path / "rows.jsonl")
    assert on_dask.executor == "dask" and on_dask.workers == 2
    assert [r.key for r in on_dask.rows] == [r.key for r in local.rows]
    for a, b in zip(on_dask.rows, local.rows):
        assert (a.status, a.value_initial, a.closed_loop_cost, a.steps) == (
            b.status, b.value_initial, b.closed_loop_cost, b.steps)
        assert a.certificates == b.certificates
        assert (a.certificate or {}).get("constants") == (b.certificate or {}).get("constants")
    assert on_dask.recommendation.candidates == local.recommendation.candidates == 4
    assert len(lines(tmp_path / "rows.jsonl")) == 4
    built = Counter((r.worker, key) for r in on_dask.rows for key in r.built)
    assert max(built.values()) == 1  # each worker builds each solver once


def test_scheduler_address_reaches_the_same_cluster(cluster, tmp_path: Path) -> None:
    store = tmp_path / "rows.jsonl"
    first = sweep(SCALAR, N="6", Ntilde="3", certify=False, scheduler=cluster.scheduler_address,
                  out=store)
    assert first.executor == "dask" and first.computed == 1
    again = sweep(SCALAR, N="6", Ntilde="3", certify=False, scheduler=cluster.scheduler_address,
                  out=store)
    assert (again.computed, again.reused) == (0, 1)
