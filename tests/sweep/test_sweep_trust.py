"""An edited sweep store never changes a value or the recommendation (issue 30, item 10).

Rows edited by hand (an alpha of 0.99 certified, ``J = "abc"``, another ``N``) are detected
by their keyed digest or, re-signed with the key, by the row schema; the rerun computes them
again and reports the values and recommendation of the unedited run.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
from pathlib import Path

import pytest

from hcmpc.execution import digests

from .conftest import lines

#: four a priori scalar pairs; with target 0.9 only N = 7 qualifies, (7, 2) the cheapest
ARGS = ["sweep", "scalar", "--N", "6:7", "--Ntilde", "2:3", "--mode", "a-priori",
        "--target-alpha", "0.9", "--workers", "1", "--out", "rows.jsonl", "--json"]
#: the columns compared (timings aside: they differ between any two runs)
COLUMNS = ("N", "Ntilde", "status", "alpha", "alpha_by", "omega", "alpha_rdp", "alpha_implicit",
           "omega_rdp", "omega_implicit", "value_initial", "closed_loop_cost", "steps")


def _values(data: dict) -> tuple[list, dict]:
    pairs = sorted((tuple(p[c] for c in COLUMNS) for p in data["pairs"]), key=repr)
    rec = {k: v for k, v in (data["recommendation"] or {}).items() if k != "mean_solve_ms"}
    return pairs, rec


def _sign(row: dict, key: bytes) -> None:
    body = {k: v for k, v in row.items() if k != "mac"}
    msg = json.dumps([None, body], sort_keys=True, separators=(",", ":")).encode()
    row["mac"] = hmac.new(key, msg, hashlib.sha256).hexdigest()


def _row(rows: list[dict], N: int, Nt: int) -> dict:
    return next(r for r in rows if (r["N"], r["Ntilde"]) == (N, Nt))


@pytest.mark.parametrize("mac", ["stale", "forged without the key"])
def test_an_edited_alpha_does_not_drive_the_recommendation(mac: str, cli) -> None:
    first = cli(*ARGS)
    assert first.code == 0, first.err
    assert (first.json["recommendation"]["N"], first.json["recommendation"]["Ntilde"]) == (7, 2)
    store = Path("rows.jsonl")
    rows = lines(store)
    cheap = _row(rows, 6, 2)
    cheap["certificate"]["certificates"]["alpha_implicit"].update(value=0.99, status="certified")
    if mac != "stale":
        _sign(cheap, os.urandom(32))
    store.write_text("".join(json.dumps(r) + "\n" for r in rows))
    again = cli(*ARGS)
    assert again.code == 0, again.err
    assert _values(again.json) == _values(first.json)
    assert (again.json["computed"], again.json["reused"]) == (1, 3)
    assert "keyed digest does not verify" in again.err


@pytest.mark.parametrize("edit", ["J is text", "another N", "alpha above 1"])
def test_a_row_resigned_with_the_key_is_still_checked_against_its_grid_point(
        edit: str, cli) -> None:
    first = cli(*ARGS)
    assert first.code == 0, first.err
    store = Path("rows.jsonl")
    rows = lines(store)
    row = _row(rows, 7, 3)
    if edit == "J is text":
        row["closed_loop_cost"] = "abc"
    elif edit == "another N":
        row["N"] = 6
    else:
        row["certificate"]["certificates"]["alpha_rdp"].update(value=1.5, status="certified")
    _sign(row, digests.store_key())  # even an attacker who can read the key
    store.write_text("".join(json.dumps(r) + "\n" for r in rows))
    again = cli(*ARGS)
    assert again.code == 0, again.err
    assert _values(again.json) == _values(first.json)
    assert (again.json["computed"], again.json["reused"]) == (1, 3)
    assert "fail verification and are computed again" in again.err
