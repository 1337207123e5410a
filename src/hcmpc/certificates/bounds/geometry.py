"""Small-polytope geometry of the global method: inscribed balls, triangulations, facets."""

from __future__ import annotations

import numpy as np

from hcmpc.certificates.bounds.laws import PartitionError


def chebyshev(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball in ``H x <= h`` (radius < 0: empty).

    cddlib's simplex (an order of magnitude less overhead than scipy's HiGHS
    wrapper on these small LPs), with HiGHS as the fallback.
    """
    import cdd
    from scipy.optimize import linprog

    norms = np.linalg.norm(H, axis=1)
    nx = H.shape[1]
    mat = cdd.matrix_from_array(np.column_stack([h, -H, -norms]),  # type: ignore[arg-type]
                                rep_type=cdd.RepType.INEQUALITY)
    mat.obj_type = cdd.LPObjType.MAX
    mat.obj_func = [0.0] * (nx + 1) + [1.0]
    lp = cdd.linprog_from_matrix(mat)
    try:
        cdd.linprog_solve(lp)
        solved = lp.status == cdd.LPStatusType.OPTIMAL
    except RuntimeError:  # cddlib's simplex cycling: HiGHS below
        solved = False
    if solved:
        sol = np.asarray(lp.primal_solution, dtype=float)
        return sol[:nx], float(sol[nx])
    c = np.zeros(nx + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.column_stack([H, norms]), b_ub=h,
                  bounds=[(None, None)] * (nx + 1), method="highs")
    if res.status == 2:
        return np.zeros(nx), -1.0
    if res.status != 0:
        raise PartitionError(f"Chebyshev-centre LP failed: {res.message}")
    return np.asarray(res.x[:nx]), float(res.x[-1])


def pulling_simplices(points: np.ndarray) -> list[np.ndarray]:
    """Index arrays of a triangulation of the convex hull of ``points``.

    The hull is triangulated in its own affine hull (a thin cell whose vertices
    are numerically lower-dimensional gives lower-dimensional simplices).
    """
    base = points[0]
    centred = points - base
    scale = max(1.0, float(np.max(np.abs(points))))
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    k = int(np.sum(sv > 1e-10 * scale))
    if k == 0:
        return [np.array([0])]
    coords = centred @ vt[:k].T
    if k == 1:
        order = np.argsort(coords[:, 0])
        return [np.array([order[0], order[-1]])]
    hull = _hull(coords)
    apex = int(hull.vertices[0])
    out = []
    for simplex in hull.simplices:
        if apex in simplex:
            continue
        idx = np.concatenate([[apex], simplex])
        edges = coords[idx[1:]] - coords[apex]
        if abs(np.linalg.det(edges)) > 1e-14 * max(1.0, float(np.max(np.abs(edges)))) ** k:
            out.append(idx)
    return out


def simplices(points: np.ndarray) -> list[np.ndarray]:
    """Index arrays of a triangulation of the convex hull of ``points``, of well-shaped simplices.

    Qhull's Delaunay triangulation (in the hull's own affine hull): its simplices are
    rounder than the pulling triangulation's fan from one vertex, so the Bernstein bounds
    on them close with fewer bisections (on the 6-D instance of
    ``benchmarks/certify_hard.py`` at ``(10, 5)``: about 140 000 simplices examined for
    ``rdp``'s infimum instead of more than the 200 000 budget). It is used only when its
    flat simplices dropped, the volumes add up to the hull's (relative 1e-9: no gap);
    otherwise, or when Qhull fails, :func:`pulling_simplices`.
    """
    from scipy.spatial import ConvexHull, Delaunay, QhullError

    base = points[0]
    centred = points - base
    scale = max(1.0, float(np.max(np.abs(points))))
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    k = int(np.sum(sv > 1e-10 * scale))
    if k < 2 or points.shape[0] == k + 1:
        return pulling_simplices(points)
    coords = centred @ vt[:k].T
    try:
        tri = Delaunay(coords, qhull_options="Qt Qbb Qc")
        volume = ConvexHull(coords).volume
    except QhullError:
        return pulling_simplices(points)
    edges = coords[tri.simplices[:, 1:]] - coords[tri.simplices[:, :1]]
    sizes = np.abs(np.linalg.det(edges))
    keep = sizes > 1e-14 * max(1.0, float(np.max(np.abs(edges)))) ** k
    factorial = float(np.prod(np.arange(1, k + 1)))
    if abs(float(np.sum(sizes[keep])) / factorial - volume) > 1e-9 * volume:
        return pulling_simplices(points)
    return [np.asarray(s) for s in tri.simplices[keep]]


def _hull(coords: np.ndarray):
    """Qhull's hull of ``coords``; on a precision error (a tiny or flat cell) again with
    exact pre-merges (``Qx``), then wide facets allowed (``Q12``), as Qhull's manual suggests."""
    from scipy.spatial import ConvexHull, QhullError

    for options in (None, "Qt Qx", "Qt Q12"):
        try:
            return ConvexHull(coords, qhull_options=options)
        except QhullError as err:
            last = err
    raise PartitionError(f"the triangulation of a cell failed: {str(last).splitlines()[0]}")


def facet_rows(H: np.ndarray, h: np.ndarray, V: np.ndarray, scale: float,
               first: int = 0) -> list[int]:
    """Rows of ``H x <= h`` that are facets of the polytope with vertices ``V`` (one per facet).

    Only rows from ``first`` on are candidates (the caller knows the others are not wanted).
    """
    nx = H.shape[1]
    if V.shape[0] <= nx or np.linalg.matrix_rank(V - V[0], tol=1e-12 * scale) < nx:
        raise PartitionError("a leaf has no interior (degenerate partition)")
    tight = np.abs(V @ H[first:].T - h[first:]) <= 1e-9 * scale  # (vertices, rows)
    facets: list[int] = []
    for i in first + np.nonzero(tight.sum(axis=0) >= nx)[0]:
        on = V[tight[:, i - first]]
        if np.linalg.matrix_rank(on - on[0], tol=1e-12 * scale) < nx - 1:
            continue
        # the same row as a facet kept already, or as a row before ``first`` (np.allclose's
        # test, all at once)
        F = H[list(range(first)) + facets]
        g = h[list(range(first)) + facets]
        same = (np.all(np.abs(F - H[i]) <= 1e-12 + 1e-5 * np.abs(F), axis=1)
                & (np.abs(g - h[i]) <= 1e-12 * scale))
        if not np.any(same):
            facets.append(int(i))
    return facets
