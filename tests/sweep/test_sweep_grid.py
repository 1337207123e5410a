"""Horizon ranges, pairs and initial-state grids (hcmpc.sweep.grid)."""

from __future__ import annotations

import numpy as np
import pytest

from hcmpc.exceptions import ConfigError
from hcmpc.sets import Box, Polytope
from hcmpc.sweep import grid, parse_horizons, x0_grid


@pytest.mark.parametrize(("spec", "expected"), [
    ("6:20", tuple(range(6, 21))),
    ("2:10:2", (2, 4, 6, 8, 10)),
    ("5,6,7", (5, 6, 7)),
    ("5, 8:10", (5, 8, 9, 10)),
    ("7", (7,)),
    ("3:3", (3,)),
    (7, (7,)),
    (range(3, 6), (3, 4, 5)),
    ([9, 5, 9], (9, 5)),
    (np.arange(2, 4), (2, 3)),
])
def test_parse_horizons(spec, expected) -> None:
    assert parse_horizons("N", spec) == expected


@pytest.mark.parametrize(("spec", "match"), [
    ("6:", r"^--N: expected integers in 'a', 'a:b'"),
    ("a:b", r"^--N: expected integers"),
    ("1:2:3:4", r"^--N: expected 'a', 'a:b' or 'a:b:step'"),
    ("9:3", r"^--N: the range '9:3' is empty: 3 < 9"),
    ("2:9:0", r"^--N: the step of '2:9:0' must be a positive integer"),
    ("5,,6", r"^--N: expected comma-separated integers"),
    ("0:3", r"^--N: horizons must be positive integers, got 0"),
    ([], r"^--N: no horizon values given"),
    ([5, 2.5], r"^--N\[1\]: expected an integer, got number 2.5"),
    (True, r"^--N: expected integers"),
    (3.0, r"^--N: expected an integer, a list of integers or a range"),
])
def test_parse_horizons_errors(spec, match) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_horizons("--N", spec)


def test_pairs_and_skip_reasons() -> None:
    assert grid.pairs((5, 6), (2, 7)) == [(5, 2), (5, 7), (6, 2), (6, 7)]
    assert grid.skip_reason(5, 3) == ""
    assert grid.skip_reason(5, 7) == "needs N >= 2 and 2 <= Ntilde <= N, got (5, 7)"
    assert grid.skip_reason(1, 1) and grid.skip_reason(4, 1)


def test_parse_states() -> None:
    assert grid.parse_states("x0s", 5.0, 1) == ((5.0,),)
    assert grid.parse_states("x0s", [[1, 2], [3, 4], [1, 2]], 2) == ((1.0, 2.0), (3.0, 4.0))
    with pytest.raises(ConfigError, match=r"^x0s: expected one state or a list of states with 2"):
        grid.parse_states("x0s", [1, 2, 3], 2)
    with pytest.raises(ConfigError, match=r"^x0s: states must be finite"):
        grid.parse_states("x0s", [np.nan], 1)


def test_x0_grid_box_and_polytope() -> None:
    box = Box([-5.0], [5.0])
    assert x0_grid(box, 3) == ((-5.0,), (0.0,), (5.0,))
    assert x0_grid(box, 1) == ((0.0,),)
    triangle = Polytope([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, 1.0])
    states = x0_grid(triangle, 3)  # the corners and edge midpoints, not (1, 1) etc.
    assert len(states) == 6 and (0.5, 0.5) in states and (1.0, 1.0) not in states
    assert all(triangle.contains(np.array(s)) for s in states)


def test_x0_grid_errors() -> None:
    with pytest.raises(ConfigError, match=r"^--x0-grid: expected a positive integer"):
        x0_grid(Box([-1.0], [1.0]), 0, "--x0-grid")
    with pytest.raises(ConfigError, match=r"^--x0-grid: 20 points per coordinate in 4 dimensions"):
        x0_grid(Box(-np.ones(4), np.ones(4)), 20, "--x0-grid")
    with pytest.raises(ConfigError, match=r"X1 is empty or unbounded"):
        x0_grid(Box([-1.0], [np.inf]), 3)
