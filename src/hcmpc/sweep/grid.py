"""The grid of a sweep: horizon ranges, pairs ``(N, Ntilde)`` and initial states.

Horizons are given as integers, sequences of integers, :class:`range` objects
or text: ``"6:20"`` (both ends included), ``"2:10:2"`` (a step), ``"5,6,7"``
(a list) or a mix such as ``"5,8:12"``. Every combination is a pair; a pair
outside the HC-MPC family (``N >= 2`` and ``2 <= Ntilde <= N``, eq:VN_Ntilde) is
kept as a *skipped* row, not evaluated.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from hcmpc._validate import describe
from hcmpc.exceptions import ConfigError

#: most initial states a sweep accepts from ``x0_grid`` (K ** nx grows fast)
MAX_GRID_STATES = 10_000


def _parse_item(field: str, text: str) -> list[int]:
    parts = text.split(":")
    if len(parts) > 3:
        raise ConfigError(field, f"expected 'a', 'a:b' or 'a:b:step', got {text!r}")
    try:
        numbers = [int(p) for p in parts]
    except ValueError as err:
        raise ConfigError(field, f"expected integers in 'a', 'a:b' or 'a:b:step', got "
                                 f"{text!r}") from err
    if len(numbers) == 1:
        return numbers
    start, stop = numbers[0], numbers[1]
    step = numbers[2] if len(numbers) == 3 else 1
    if step < 1:
        raise ConfigError(field, f"the step of {text!r} must be a positive integer, got {step}")
    if stop < start:
        raise ConfigError(field, f"the range {text!r} is empty: {stop} < {start} (a:b includes "
                                 "both ends and counts up)")
    return list(range(start, stop + 1, step))


def parse_horizons(field: str, spec: Any) -> tuple[int, ...]:
    """Horizon values from an integer, a sequence, a :class:`range` or a text spec.

    Parameters
    ----------
    field : str
        Name reported in errors (``"N"``, ``"--Ntilde"``).
    spec : int, iterable of int, range or str
        ``"a:b"`` includes both ends; ``"a:b:step"`` counts up by ``step``;
        commas separate items (``"5,8:12"``).

    Returns
    -------
    tuple of int
        The values in the given order, duplicates removed.

    Raises
    ------
    ConfigError
        Not integers, an empty or malformed range, or a value below 1.
    """
    values: list[int]
    if isinstance(spec, str):
        items = [p.strip() for p in spec.split(",")]
        if not all(items):
            raise ConfigError(field, f"expected comma-separated integers or ranges a:b, got "
                                     f"{spec!r}")
        values = [v for item in items for v in _parse_item(field, item)]
    elif isinstance(spec, bool):
        raise ConfigError(field, f"expected integers, got {describe(spec)}")
    elif isinstance(spec, (int, np.integer)):
        values = [int(spec)]
    elif isinstance(spec, Iterable):
        values = []
        for i, v in enumerate(spec):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ConfigError(f"{field}[{i}]", f"expected an integer, got {describe(v)}")
            values.append(int(v))
    else:
        raise ConfigError(field, f"expected an integer, a list of integers or a range such as "
                                 f"'6:20', got {describe(spec)}")
    if not values:
        raise ConfigError(field, "no horizon values given")
    low = min(values)
    if low < 1:
        raise ConfigError(field, f"horizons must be positive integers, got {low}")
    return tuple(dict.fromkeys(values))


def valid_pair(N: int, Ntilde: int) -> bool:
    """Whether ``(N, Ntilde)`` is an HC-MPC pair: ``N >= 2`` and ``2 <= Ntilde <= N``."""
    return N >= 2 and 2 <= Ntilde <= N


def skip_reason(N: int, Ntilde: int) -> str:
    """Why a pair is not evaluated (empty for a valid pair)."""
    if valid_pair(N, Ntilde):
        return ""
    return f"needs N >= 2 and 2 <= Ntilde <= N, got ({N}, {Ntilde})"


def pairs(N: Sequence[int], Ntilde: Sequence[int]) -> list[tuple[int, int]]:
    """Every ``(N, Ntilde)`` combination, ``N`` outer, in the given orders."""
    return list(itertools.product(N, Ntilde))


def parse_states(field: str, x0s: Any, nx: int) -> tuple[tuple[float, ...], ...]:
    """Initial states as tuples of ``nx`` finite floats (one state or a sequence of states)."""
    try:
        arr = np.asarray(x0s, dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigError(field, f"expected states of {nx} numbers, got {describe(x0s)}") from err
    if arr.ndim <= 1 and arr.size == nx:
        arr = arr.reshape(1, nx)
    if arr.ndim != 2 or arr.shape[1] != nx or arr.shape[0] == 0:
        raise ConfigError(field, f"expected one state or a list of states with {nx} entries "
                                 f"each, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, "states must be finite numbers")
    return tuple(dict.fromkeys(tuple(float(v) for v in row) for row in arr))


def _bounding_box(E: np.ndarray, e: np.ndarray, field: str) -> tuple[np.ndarray, np.ndarray]:
    n = E.shape[1]
    lower, upper = np.empty(n), np.empty(n)
    from scipy.optimize import linprog

    for i in range(n):
        for sign, out in ((1.0, lower), (-1.0, upper)):
            c = np.zeros(n)
            c[i] = sign
            res = linprog(c, A_ub=E, b_ub=e, bounds=(None, None), method="highs")
            if res.status != 0:
                raise ConfigError(field, "X1 is empty or unbounded; --x0-grid needs a bounded "
                                         "polyhedral X1 (give states with --x0)")
            out[i] = sign * res.fun
    return lower, upper


def x0_grid(X1: Any, K: int, field: str = "x0_grid") -> tuple[tuple[float, ...], ...]:
    """``K`` points per coordinate over the bounding box of ``X1``, kept where they lie in ``X1``.

    Parameters
    ----------
    X1 : Constraint
        An affine set without linking terms (a box or a polytope).
    K : int >= 1
        Points per coordinate (``numpy.linspace`` over the box, ends included;
        ``K = 1`` gives the box's centre).
    field : str
        Name reported in errors (the CLI's ``--x0-grid``).

    Raises
    ------
    ConfigError
        ``K`` is not a positive integer, ``X1`` is not a bounded polyhedron,
        or ``K ** nx`` exceeds :data:`MAX_GRID_STATES`.
    """
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ConfigError(field, f"expected a positive integer, got {describe(K)}")
    if not getattr(X1, "is_affine", False):
        raise ConfigError(field, "needs a polyhedral X1 (box or polytope); give the states "
                                 "with --x0 (x0s=...) instead")
    rows = X1.affine_rows()
    if rows.links_previous:
        raise ConfigError(field, "X1 links consecutive states; give the states with --x0")
    nx = rows.E.shape[1]
    if int(K) ** nx > MAX_GRID_STATES:
        raise ConfigError(field, f"{K} points per coordinate in {nx} dimensions are {K}**{nx} "
                                 f"states (more than {MAX_GRID_STATES}); choose a smaller K or "
                                 "give the states with --x0")
    lower, upper = _bounding_box(rows.E, rows.e, field)
    axes = [np.linspace(lo, hi, int(K)) if K > 1 else np.array([(lo + hi) / 2])
            for lo, hi in zip(lower, upper)]
    points = [np.array(p) for p in itertools.product(*axes)]
    inside = [p for p in points if X1.contains(p)]
    if not inside:
        raise ConfigError(field, "no grid point lies in X1; choose another K")
    return tuple(tuple(float(v) for v in p) for p in inside)
