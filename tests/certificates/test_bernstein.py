"""Round-off counts against a Bernstein proof (issue 31 item 2).

The held-out 3-D instance of the issue had forms with entries of 1.8e7 (large constant parts
that cancel) and a denominator of 1.1e-4 on a cell: the old test accepted coefficients up to
``1e-12 (M1 + |t| M2)`` above zero and "proved" an alpha_rdp 0.026 above a value attained in
X1. Here the same conditioning on one segment: ``q2 = 1e-4`` and a numerator whose terms
are of size 1e8 (their ``scale``), with the ratio's maximum between the vertices and the
midpoints the search evaluates, so only the proof can find it.
"""

from __future__ import annotations

import numpy as np
import pytest

from hcmpc.certificates.bounds.bernstein import bound_inf, bound_sup, margin


def _segment(r2: float, r1: float, r0: float, q2: float):
    """Forms on z = (x, 1) of ``q1 = q2 (r2 x^2 + r1 x + r0)`` and ``q2`` (constant) on [0, 1]."""
    P1 = q2 * np.array([[r2, 0.5 * r1], [0.5 * r1, r0]])
    P2 = np.array([[0.0, 0.0], [0.0, q2]])
    Z = np.array([[[0.0, 1.0], [1.0, 1.0]]])
    return Z, P1[None], P2[None]


def _sampled_max(P1, P2, n=20001):
    x = np.linspace(0.0, 1.0, n)
    z = np.stack([x, np.ones_like(x)], axis=1)
    return float(np.max(np.einsum("ni,ij,nj->n", z, P1[0], z) / np.einsum("ni,ij,nj->n", z, P2[0], z)))


def test_an_ill_conditioned_cell_is_not_proven_below_an_attained_value():
    # r(x) = -(x - 0.3)^2: vertices and the midpoint give at most -0.04, the sup is 0
    Z, P1, P2 = _segment(-1.0, 0.6, -0.09, 1e-4)
    S1 = np.full_like(P1, 1e8)  # the numerator's terms were of size 1e8 (they cancelled)
    out = bound_sup(Z, P1, P2, 1e-6, 5000, S1=S1)
    true = _sampled_max(P1, P2)
    assert true == pytest.approx(0.0, abs=1e-8)
    assert out.value >= true - 1e-12, (out, true)  # never a bound below an attained value
    assert not out.proven  # the margin 1e-4 never falls below tol * q2 = 1e-10


def test_a_well_conditioned_cell_is_still_proven_within_the_tolerance():
    Z, P1, P2 = _segment(-1.0, 0.6, -0.09, 1e-4)
    out = bound_sup(Z, P1, P2, 1e-6, 200_000)
    assert out.proven and out.value >= _sampled_max(P1, P2) - 1e-15
    assert out.value - out.witness_value <= 1e-6


def test_an_identically_constant_ratio_is_proven_within_the_tolerance():
    # q1 = 2 q2 exactly: the coefficients of q1 - 2 q2 are 0, which proves nothing by itself
    P2 = np.array([[[1.0, 0.0], [0.0, 1.0]]])
    Z = np.array([[[0.0, 1.0], [1.0, 1.0]]])
    out = bound_inf(Z, 2.0 * P2, P2, 1e-6, 1000)
    assert out.proven and 2.0 - 1e-6 <= out.value <= 2.0


def test_the_margin_is_gamma_of_the_products_and_the_forms_roundoff():
    u = np.finfo(float).eps / 2
    assert margin(5) > 12 * u + 1e-12 and margin(5) < 1.01e-12


def test_a_concave_piece_is_proven_by_its_tangent_plane_without_bisection():
    # r(x) = -(x - 0.3)^2 + 1 on [0, 1] with q2 = 1: q1 - t q2 is concave; one QP proves it
    Z, P1, P2 = _segment(-1.0, 0.6, 0.91, 1.0)
    out = bound_sup(Z, P1, P2, 1e-6, 200_000)
    assert out.proven and out.value >= 1.0 and out.value - 1.0 <= 1e-6
    assert out.witness_value == pytest.approx(1.0, abs=1e-12)  # the maximiser, x = 0.3
    assert out.simplices <= 2


def test_the_tangent_bound_is_never_below_a_sampled_value():
    from hcmpc.certificates.bounds.curvature import tangent_bound

    rng = np.random.default_rng(1)
    for k1 in (2, 3, 4, 5):
        M = rng.normal(size=(200, k1, k1))
        C = -np.einsum("sij,skj->sik", M, M) + 0.05 * rng.normal(size=(200, k1, k1))
        C = 0.5 * (C + np.swapaxes(C, 1, 2))
        bound, _ = tangent_bound(C, np.zeros_like(C))
        b = rng.dirichlet(np.ones(k1), size=(200, 300))
        values = np.einsum("spi,sij,spj->sp", b, C, b).max(axis=1)
        assert np.all(bound >= values - 1e-12)


def test_a_ratio_zero_within_roundoff_is_proven_at_its_roundoff_not_at_the_tolerance():
    # q1 = 0 exactly (terms of size 1 cancelled), q2 convex and positive: sup q1/q2 = 0
    P2 = np.array([[[1.0, 0.0], [0.0, 0.5]]])
    Z = np.array([[[-1.0, 1.0], [1.0, 1.0]]])
    out = bound_sup(Z, np.zeros_like(P2), P2, 1e-6, 1000, S1=np.ones_like(P2))
    assert out.proven and out.witness_value == 0.0
    assert 0.0 < out.value < 1e-9  # the round-off in ratio units, counted against the claim
