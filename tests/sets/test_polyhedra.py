

def test_dedupe_keeps_distinct_large_points():
    """Points far beyond ``2**63 * tol`` are compared as rounded floats, not cast to int64
    (the cast overflowed silently and merged or kept points at random)."""
    import numpy as np

    from hcmpc.sets._polyhedra import dedupe_points

    pts = np.array([[1e9, 0.0], [1e9 + 1.0, 0.0], [1e9, 0.0], [-1e9, 5.0]])
    out = dedupe_points(pts, 1e-11)
    assert out.shape[0] == 3
    assert {tuple(p) for p in out} == {(1e9, 0.0), (1e9 + 1.0, 0.0), (-1e9, 5.0)}
