"""``X1 ⊆ X2`` over every row of ``X2``, CBF rows included (issue 30, item 5)."""

from __future__ import annotations

import numpy as np

from hcmpc.sets.inclusion import pair_inclusion
from hcmpc.sets.nonlinear import CBFConstraint, Intersection, NormBound
from hcmpc.sets.polyhedral import Box

INNER = Box([-2.0, -2.0], [2.0, 2.0])
OUTER = Box([-15.0, -15.0], [15.0, 15.0])
CBF = CBFConstraint(0.01, a=np.array([[1.0, 0.0]]), b=np.array([0.5]))


def test_a_cbf_row_of_x2_that_x1_lacks_fails_the_inclusion() -> None:
    ok, why = pair_inclusion(INNER, Intersection((OUTER, CBF)))
    assert not ok and "CBF row" in why


def test_the_same_cbf_row_in_both_sets_passes() -> None:
    assert pair_inclusion(Intersection((INNER, CBF)), Intersection((OUTER, CBF))) == (True, "")


def test_a_cbf_row_of_x1_alone_is_harmless() -> None:
    assert pair_inclusion(Intersection((INNER, CBF)), OUTER) == (True, "")


def test_single_state_rows_still_decide() -> None:
    assert pair_inclusion(INNER, None) == (True, "")
    ok, why = pair_inclusion(OUTER, INNER)
    assert not ok and "row" in why


def test_a_part_that_is_not_affine_is_not_verified() -> None:
    ok, why = pair_inclusion(INNER, Intersection((OUTER, NormBound(np.eye(2), 20.0))))
    assert not ok and "not affine" in why
