"""Vertices of a polytope by brute force, with no hcmpc code: the independent check of the
invariant-set tests."""

from __future__ import annotations

import itertools

import numpy as np


def brute_vertices(H: np.ndarray, h: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Vertices of {x : H x <= h}: every nonsingular n-subset of rows, kept when feasible."""
    n = H.shape[1]
    found: list[np.ndarray] = []
    for rows in itertools.combinations(range(H.shape[0]), n):
        sub = H[list(rows)]
        if abs(np.linalg.det(sub)) < 1e-10:
            continue
        v = np.linalg.solve(sub, h[list(rows)])
        if np.all(H @ v <= h + tol) and not any(np.allclose(v, w, atol=1e-8) for w in found):
            found.append(v)
    return np.array(found)
