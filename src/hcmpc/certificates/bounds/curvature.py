"""A second-order (tangent-plane) bound of a quadratic over a simplex, for concave pieces.

On a simplex with homogeneous vertices ``z_0 .. z_k`` the function ``f = q1 - t q2`` is
``f(b) = b' C b`` in barycentric ``b`` on the unit simplex, ``C = B1 - t B2`` its
Bernstein coefficients (:mod:`~hcmpc.certificates.bounds.bernstein`). For any point
``b*`` of the simplex, with ``g = 2 C b*`` and ``d = b - b*`` (``sum d = 0``),

.. math:: f(b) = f(b^*) + g'd + d'Cd \\le f(b^*) + \\max_i g_i - g'b^* + 2 \\mu_+,

where ``mu_+`` bounds the largest eigenvalue of ``C`` on the tangent space
``{sum d = 0}`` from above (``|d|^2 <= 2`` on the simplex). Where ``f`` is concave there
(``mu <= 0``) and ``b*`` is its maximiser, the bound is ``max f`` itself (the tangent
plane at a KKT point): one small QP proves the simplex, with no bisection. The bound holds
for any ``b*``; the maximiser is found by enumerating the faces of the simplex (the
stationary point of ``f`` on each face's affine hull, kept where it lies in the face),
which is exact for a concave ``f`` and at most ``2**(k+1) - 1`` small solves.

Round-off: ``C`` is within ``E`` (the Bernstein margin) of the exact coefficients, so
``f`` is within ``max E`` of ``b'Cb`` on the simplex; the bound's own arithmetic and the
eigenvalue add ``gamma`` of their magnitudes (Weyl's inequality for ``mu``).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

_U = float(np.finfo(float).eps) / 2.0


def _tangent_basis(k1: int) -> np.ndarray:
    """An orthonormal basis (k1, k1-1) of ``{d : sum d = 0}``."""
    q, _ = np.linalg.qr(np.eye(k1) - 1.0 / k1)
    return q[:, : k1 - 1]


def _face_maximisers(C: np.ndarray) -> np.ndarray:
    """The best stationary point of ``b'Cb`` over the faces of the simplex, per simplex.

    On face ``F`` the stationary point with ``sum b_F = 1`` is ``C_FF^-1 1`` normalised;
    it is kept where it is nonnegative; the vertex with the largest ``C_ii`` is the start.
    """
    S, k1, _ = C.shape
    rows = np.arange(S)
    best_val = C[rows[:, None], np.arange(k1), np.arange(k1)].max(axis=1)
    best = np.zeros((S, k1))
    best[rows, np.argmax(C[:, np.arange(k1), np.arange(k1)], axis=1)] = 1.0
    for size in range(2, k1 + 1):
        for face in combinations(range(k1), size):
            idx = np.array(face)
            CF = C[:, idx[:, None], idx[None, :]]
            with np.errstate(all="ignore"):
                try:
                    y = np.linalg.solve(CF, np.ones((S, size, 1)))[:, :, 0]
                except np.linalg.LinAlgError:
                    continue
                s = y.sum(axis=1)
                b = y / s[:, None]
                val = 1.0 / s
            ok = np.isfinite(val) & np.all(np.isfinite(b), axis=1) & np.all(b >= 0.0, axis=1)
            better = ok & (val > best_val)
            if np.any(better):
                best_val[better] = val[better]
                best[better] = 0.0
                best[np.ix_(np.nonzero(better)[0], idx)] = b[better]
    return best


def concave_mask(C: np.ndarray, slack: float = 1e-9) -> np.ndarray:
    """Where ``b'Cb`` is concave on the simplex up to ``slack`` of its coefficients' size
    (the largest tangent-space eigenvalue; the bound itself accounts for any excess)."""
    k1 = C.shape[1]
    if k1 < 2:
        return np.zeros(C.shape[0], dtype=bool)
    W = _tangent_basis(k1)
    T = np.einsum("ia,sij,jb->sab", W, 0.5 * (C + np.swapaxes(C, 1, 2)), W)
    mu = np.linalg.eigvalsh(T)[:, -1]
    return mu <= slack * np.max(np.abs(C), axis=(1, 2))


def tangent_bound(C: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds of the exact ``b'C*b`` over the unit simplex, and the points used.

    Parameters
    ----------
    C : ndarray, shape (S, k+1, k+1)
        Computed coefficients (symmetric), within ``E`` elementwise of the exact ``C*``.
    E : ndarray, shape (S, k+1, k+1)
        Elementwise error bounds of ``C``.

    Returns
    -------
    bound : ndarray, shape (S,)
        ``>= max b'C*b`` on the simplex (``inf`` where it could not be computed).
    points : ndarray, shape (S, k+1)
        The barycentric points ``b*`` (the maximisers where ``f`` is concave).
    """
    S, k1, _ = C.shape
    C = 0.5 * (C + np.swapaxes(C, 1, 2))
    W = _tangent_basis(k1)
    T = np.einsum("ia,sij,jb->sab", W, C, W)
    mu = np.linalg.eigvalsh(T)[:, -1] if k1 > 1 else np.zeros(S)
    scale = np.max(np.abs(C), axis=(1, 2))
    gamma = 4 * k1 * k1 * _U
    mu_plus = np.maximum(mu + gamma * k1 * scale, 0.0)
    b = _face_maximisers(C)
    g = 2.0 * np.einsum("sij,sj->si", C, b)
    fb = np.einsum("si,si->s", b, g) / 2.0
    bound = fb + np.max(g, axis=1) - np.einsum("si,si->s", g, b) + 2.0 * mu_plus
    bound += np.max(E, axis=(1, 2)) + gamma * 8.0 * scale
    return np.where(np.isfinite(bound), bound, np.inf), b
