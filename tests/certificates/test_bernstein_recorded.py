"""The branch and bound on recorded inputs: the bounds of the kernel before issue 31's
per-cell forms (``data/bernstein_recorded.npz``: the sides of ``hard_instance(3, 3)`` of
``benchmarks/certify_hard.py`` at ``(5, 2)``, each call's simplices, forms and result)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hcmpc.certificates.bounds.bernstein import bound_inf, bound_sup

DATA = np.load(Path(__file__).parent / "data" / "bernstein_recorded.npz")
CALLS = json.loads(str(DATA["meta"]))


def _inputs(call: dict):
    i = call["i"]
    return [DATA[f"{name}{i}"] for name in ("Z", "P1", "P2", "S1", "S2")]


@pytest.mark.parametrize("call", CALLS, ids=[f"{c['side']}{c['i']}" for c in CALLS])
def test_recorded_sides_are_proven_as_before(call):
    Z, P1, P2, S1, S2 = _inputs(call)
    fn = bound_sup if call["side"] == "sup" else bound_inf
    out = fn(Z, P1, P2, call["tol"], call["budget"], S1, S2)
    assert out.proven == call["proven"]
    assert abs(out.value - call["value"]) <= call["tol"]
    assert abs(out.witness_value - call["witness"]) <= call["tol"]
    # the safe side stays on its side of every attained value
    assert (out.value >= out.witness_value) if call["side"] == "sup" else (
        out.value <= out.witness_value)


@pytest.mark.parametrize("call", CALLS[:4], ids=[f"{c['side']}{c['i']}" for c in CALLS[:4]])
def test_per_cell_forms_give_the_per_simplex_result(call):
    """Forms shared by index (``cells``) are the same computation as forms per simplex."""
    Z, P1, P2, S1, S2 = _inputs(call)
    fn = bound_sup if call["side"] == "sup" else bound_inf
    keys = [np.concatenate([a.ravel(), b.ravel()]).tobytes() for a, b in zip(P1, P2)]
    first = {k: j for j, k in reversed(list(enumerate(keys)))}
    order = sorted(set(first.values()))
    cells = np.array([order.index(first[k]) for k in keys])
    per_simplex = fn(Z, P1, P2, call["tol"], call["budget"], S1, S2)
    shared = fn(Z, P1[order], P2[order], call["tol"], call["budget"], S1[order], S2[order],
                cells=cells)
    assert (shared.value, shared.witness_value, shared.proven, shared.simplices) == (
        per_simplex.value, per_simplex.witness_value, per_simplex.proven,
        per_simplex.simplices)
