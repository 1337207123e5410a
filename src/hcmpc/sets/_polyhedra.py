"""Polyhedral utilities on ``(H, h)`` arrays: generators, hulls, projection, redundancy, LPs.

Vertex enumeration and convex hulls use cddlib's double description method
(``pycddlib-standalone``, imported as :mod:`cdd`, floating-point arithmetic);
every LP is solved by HiGHS through :func:`scipy.optimize.linprog`. Rows are
kept normalised (``||H_i||_2 = 1``) so that ``h_i`` and every tolerance are
distances in state units.

A set is the pair ``(H, h)`` of ``{x : H x <= h}``. Functions that meet data
they cannot handle numerically (overflow, values beyond what double precision
LPs resolve) raise :class:`NumericalRangeError`, which callers report as "not
decided" rather than as a wrong answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.exceptions import HCMPCError
from hcmpc.sets.base import Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope

#: HiGHS feasibility tolerances (tighter than its 1e-7 default, so that checks at 1e-8 mean
#: something)
LP_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}

#: largest magnitude of any number handed to cddlib or HiGHS
MAX_MAGNITUDE = 1e12


class NumericalRangeError(HCMPCError, ArithmeticError):
    """Data outside the range that double-precision polyhedral computations resolve."""


def check_range(what: str, *arrays: np.ndarray) -> None:
    """Raise :class:`NumericalRangeError` for an entry not finite or above :data:`MAX_MAGNITUDE`."""
    for array in arrays:
        values = np.asarray(array, dtype=float)
        if values.size == 0:
            continue
        if not np.all(np.isfinite(values)):
            raise NumericalRangeError(f"{what}: the computation overflows (a value is inf or NaN)")
        big = float(np.max(np.abs(values)))
        if big > MAX_MAGNITUDE:
            raise NumericalRangeError(
                f"{what}: an entry of magnitude {big:.3g} exceeds {MAX_MAGNITUDE:.0e}, beyond what "
                "double-precision LPs resolve; rescale the states or inputs"
            )


def polyhedral_rows(constraint: Constraint | None) -> tuple[np.ndarray, np.ndarray] | None:
    """``(H, h)`` of a box, polytope or intersection of those; None for any other set."""
    if isinstance(constraint, (Box, Polytope)):
        rows = constraint.affine_rows()
        return rows.E, rows.e
    if isinstance(constraint, Intersection):
        parts = [polyhedral_rows(p) for p in constraint.parts]
        if any(p is None for p in parts):
            return None
        return (np.vstack([p[0] for p in parts if p is not None]),
                np.concatenate([p[1] for p in parts if p is not None]))
    return None


def normalize(H: np.ndarray, h: np.ndarray,
              tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray] | None:
    """Rows scaled to unit norm, zero rows dropped; None when a zero row reads ``0 <= h_i < 0``."""
    H = np.asarray(H, dtype=float).reshape(len(h), -1)
    h = np.asarray(h, dtype=float).reshape(-1)
    norms = np.linalg.norm(H, axis=1)
    zero = norms <= tol
    if np.any(h[zero] < -tol):
        return None
    keep = ~zero
    H = H[keep] / norms[keep, None]
    H[np.abs(H) < 1e-14] = 0.0  # round-off residue of projections, not data
    return H, h[keep] / norms[keep]


def unique_rows(H: np.ndarray, h: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Normalised rows with duplicates (equal up to ``tol``) merged, keeping the tightest offset."""
    if H.shape[0] <= 1:
        return H, h
    key = np.round(H / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    tight = np.full(first.size, np.inf)
    np.minimum.at(tight, inverse, h)
    order = np.argsort(first)
    return H[first[order]], tight[order]


@dataclass(frozen=True)
class Generators:
    """V-representation: ``conv(points) + cone(rays)`` (lines appear as two opposite rays)."""

    points: np.ndarray
    rays: np.ndarray


def _cdd():
    import cdd  # pycddlib-standalone: a declared dependency, imported where it is used

    return cdd


def generators(H: np.ndarray, h: np.ndarray) -> Generators:
    """Vertices and extreme rays of ``{x : H x <= h}`` by cddlib (empty arrays when empty)."""
    cdd = _cdd()
    n = H.shape[1]
    check_range("polytope rows", H, h)
    mat = cdd.matrix_from_array(np.hstack([h[:, None], -H]), rep_type=cdd.RepType.INEQUALITY)
    gen = cdd.copy_generators(cdd.polyhedron_from_matrix(mat))
    arr = np.array(gen.array, dtype=float).reshape(-1, n + 1)
    lines = sorted(gen.lin_set)
    is_point = arr[:, 0] > 0.5
    points = arr[is_point, 1:]
    rays = [arr[i, 1:] for i in range(arr.shape[0]) if not is_point[i]]
    rays += [-arr[i, 1:] for i in lines]
    return Generators(points, np.array(rays, dtype=float).reshape(-1, n))


def _interval(H: np.ndarray, h: np.ndarray) -> tuple[float, float]:
    """``[lo, hi]`` of the 1-D set ``{x : H x <= h}`` (infinite ends where unbounded)."""
    col = H[:, 0]
    hi = min((h[i] / col[i] for i in range(col.size) if col[i] > 0), default=np.inf)
    lo = max((h[i] / col[i] for i in range(col.size) if col[i] < 0), default=-np.inf)
    if np.any(h[col == 0] < 0):
        return np.inf, -np.inf
    return float(lo), float(hi)


def vertices(H: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Vertices of the bounded polytope ``{x : H x <= h}`` (an empty array when it is empty).

    Full-dimensional sets go to Qhull's halfspace intersection (robust with
    many nearly parallel facets), lower-dimensional ones to cddlib.

    Raises
    ------
    ValueError
        The polyhedron is unbounded.
    """
    n = H.shape[1]
    check_range("polytope rows", H, h)
    if n == 1:
        lo, hi = _interval(H, h)
        if lo > hi:
            return np.zeros((0, 1))
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise ValueError("the polyhedron is unbounded")
        return np.array([[lo], [hi]]) if hi > lo else np.array([[lo]])
    ball = chebyshev(H, h)
    if ball is None:
        return np.zeros((0, n))
    center, radius = ball
    scale = 1.0 + float(np.max(np.abs(h)))
    if radius > 1e-7 * scale:
        from scipy.spatial import HalfspaceIntersection, QhullError

        try:
            pts = HalfspaceIntersection(np.hstack([H, -h[:, None]]), center).intersections
        except QhullError:
            pts = None
        if pts is not None:
            if not np.all(np.isfinite(pts)) or float(np.max(np.abs(pts))) > MAX_MAGNITUDE:
                raise ValueError("the polyhedron is unbounded")
            return dedupe_points(pts, 1e-10 * scale)
    gen = generators(H, h)
    if gen.rays.shape[0]:
        raise ValueError("the polyhedron is unbounded")
    return gen.points


def hull(points: np.ndarray, rays: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised inequalities of ``conv(points) + cone(rays)`` (equalities as two rows).

    Full-dimensional point sets go to Qhull's convex hull, the rest to cddlib.
    """
    n = points.shape[1]
    rays = np.zeros((0, n)) if rays is None else rays
    check_range("hull generators", points, rays)
    if n == 1 and rays.shape[0] == 0:
        lo, hi = float(np.min(points)), float(np.max(points))
        return np.array([[1.0], [-1.0]]), np.array([hi, -lo])
    if rays.shape[0] == 0 and points.shape[0] > n:
        centered = points - points.mean(axis=0)
        sv = np.linalg.svd(centered, compute_uv=False)
        if sv[-1] > 1e-9 * (1.0 + sv[0]):
            from scipy.spatial import ConvexHull, QhullError

            try:
                eq = ConvexHull(points).equations
            except QhullError:
                eq = None
            if eq is not None:
                out = normalize(eq[:, :-1], -eq[:, -1])
                if out is not None:
                    return unique_rows(*out, tol=1e-10)
    return _cdd_hull(points, rays)


def _cdd_hull(points: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cdd = _cdd()
    n = points.shape[1]
    arr = np.vstack([np.hstack([np.ones((points.shape[0], 1)), points]),
                     np.hstack([np.zeros((rays.shape[0], 1)), rays])])
    mat = cdd.matrix_from_array(arr, rep_type=cdd.RepType.GENERATOR)
    ine = cdd.copy_inequalities(cdd.polyhedron_from_matrix(mat))
    rows = np.array(ine.array, dtype=float).reshape(-1, n + 1)
    eq = sorted(ine.lin_set)
    rows = np.vstack([rows, -rows[eq]]) if eq else rows
    out = normalize(-rows[:, 1:], rows[:, 0])
    if out is None:  # pragma: no cover - cdd never returns 0 >= positive for a nonempty input
        raise ValueError("hull: inconsistent inequality")
    return out


def dedupe_points(points: np.ndarray, tol: float) -> np.ndarray:
    """Points with near-duplicates (max-norm distance <= tol) removed."""
    if points.shape[0] <= 1:
        return points
    # rounded in floating point: an integer cast overflows (silently) for large points / tol
    key = np.round(points / tol)
    _, idx = np.unique(key, axis=0, return_index=True)
    return points[np.sort(idx)]


def lp_max(c: np.ndarray, A_ub: np.ndarray, b_ub: np.ndarray,
           A_eq: np.ndarray | None = None,
           b_eq: np.ndarray | None = None) -> tuple[int, float, np.ndarray | None]:
    """``max c^T z`` s.t. ``A_ub z <= b_ub`` (``A_eq z = b_eq``): ``(status, value, z)`` by HiGHS.

    Status as :func:`scipy.optimize.linprog` (0 optimal, 2 infeasible, 3 unbounded).
    """
    from scipy.optimize import linprog
    check_range("LP data", c, A_ub, b_ub, *(a for a in (A_eq, b_eq) if a is not None))
    # tight tolerances first; HiGHS's defaults and its interior point method when it reports
    # numerical difficulties (status 4)
    for method, options in (("highs", LP_OPTIONS), ("highs", {}), ("highs-ipm", {})):
        res = linprog(-c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=(None, None),
                      method=method, options=options)
        if res.status in (0, 2, 3):
            break
    else:
        raise NumericalRangeError(f"an LP could not be solved reliably ({res.message})")
    value = -float(res.fun) if res.status == 0 else float("nan")
    return int(res.status), value, (res.x if res.status == 0 else None)


def lp_max_blocks(blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                  ) -> list[tuple[int, float, np.ndarray | None]]:
    """Solve independent LPs ``max c_k^T z_k`` s.t. ``A_k z_k <= b_k`` as one block-diagonal LP.

    The blocks share no variable, so an optimum of the sum is an optimum of
    every block: one HiGHS call instead of one per block. When the joint LP
    is not solved (some block infeasible or unbounded) each block is solved
    on its own, so that every status is that block's.
    """
    from scipy.optimize import linprog
    from scipy.sparse import block_diag

    if not blocks:
        return []
    for c, A_ub, b_ub in blocks:
        check_range("LP data", c, A_ub, b_ub)
    c_all = np.concatenate([b[0] for b in blocks])
    A_all = block_diag([b[1] for b in blocks], format="csr")
    b_all = np.concatenate([b[2] for b in blocks])
    res = linprog(-c_all, A_ub=A_all, b_ub=b_all, bounds=(None, None), method="highs",
                  options=LP_OPTIONS)
    if res.status != 0:
        return [lp_max(*b) for b in blocks]
    out: list[tuple[int, float, np.ndarray | None]] = []
    start = 0
    for c, _, _ in blocks:
        z = res.x[start:start + c.size]
        out.append((0, float(c @ z), z))
        start += c.size
    return out


def remove_redundant(H: np.ndarray, h: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Drop rows implied by the others (LP: ``max H_i x`` over the other rows ``<= h_i + tol``).

    Rows must be normalised; ``tol`` is the slack (in state units) below which a
    row counts as implied. One block-diagonal LP tests every row against all
    others; rows it finds necessary are kept, and the others are re-tested one
    by one against the rows still kept (so that of two near-duplicates one stays).
    """
    H, h = unique_rows(H, h, tol=1e-10)
    m = H.shape[0]
    if m <= 1 or chebyshev(H, h) is None:
        return H, h

    def block(i: int, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        others = keep.copy()
        others[i] = False
        # the row itself, loosened by 1, keeps the LP bounded along H_i
        return H[i], np.vstack([H[others], H[i]]), np.concatenate([h[others], [h[i] + 1.0]])

    everything = np.ones(m, dtype=bool)
    first = lp_max_blocks([block(i, everything) for i in range(m)])
    keep = np.ones(m, dtype=bool)
    for i, (status, value, _) in enumerate(first):
        if status == 0 and value > h[i] + tol:
            continue  # necessary even with every other row present
        status, value, _ = lp_max(*block(i, keep))
        if status == 0 and value <= h[i] + tol:
            keep[i] = False
    return H[keep], h[keep]


def chebyshev(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Center and radius of the largest ball in ``{x : H x <= h}`` (capped at 1e6), or None."""
    n = H.shape[1]
    c = np.zeros(n + 1)
    c[-1] = 1.0
    norms = np.linalg.norm(H, axis=1)
    A_ub = np.vstack([np.hstack([H, norms[:, None]]), np.eye(1, n + 1, n)])
    b_ub = np.concatenate([h, [1e6]])
    status, value, z = lp_max(c, A_ub, b_ub)
    if status != 0 or z is None or value < -1e-9 * (1.0 + float(np.max(np.abs(h), initial=0.0))):
        return None
    return z[:n], max(float(value), 0.0)


def is_bounded(H: np.ndarray, h: np.ndarray) -> bool:
    """Whether ``{x : H x <= h}`` is bounded (2 n LPs; an empty set counts as bounded)."""
    n = H.shape[1]
    for i in range(n):
        for sign in (1.0, -1.0):
            status, _, _ = lp_max(sign * np.eye(n)[i], H, h)
            if status == 3:
                return False
    return True


def step_margins(A: np.ndarray, B: np.ndarray, points: np.ndarray,
                 target: tuple[np.ndarray, np.ndarray],
                 inputs: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """For each point ``x``: ``min_{u in U} max_i (G (A x + B u) - g)_i`` and the minimising ``u``.

    A margin ``<= 0`` means some admissible input maps ``x`` into the target
    ``{y : G y <= g}``. One LP per point (variables ``u`` and the margin ``t``),
    solved together as one block-diagonal LP.

    Returns
    -------
    (margins, inputs) : ndarray (p,), ndarray (p, nu)
        ``nan`` margins where the LP failed.
    """
    G, g = target
    Hu, hu = inputs
    nu = B.shape[1]
    check_range("dynamics and sets", A, B, G, g, Hu, hu, points)
    GB = G @ B
    GA = G @ A
    block_A = np.vstack([np.hstack([GB, -np.ones((G.shape[0], 1))]),
                         np.hstack([Hu, np.zeros((Hu.shape[0], 1))]),
                         -np.eye(1, nu + 1, nu)])
    c = np.zeros(nu + 1)
    c[-1] = -1.0
    # margins below -floor are reported as -floor (the point is well inside either way); the
    # floor keeps every block bounded when U is unbounded
    floor = 1.0 + float(np.max(np.abs(g), initial=0.0))
    blocks = [(c, block_A, np.concatenate([g - GA @ x, hu, [floor]])) for x in points]
    margins = np.full(points.shape[0], np.nan)
    best = np.full((points.shape[0], nu), np.nan)
    for k, (status, value, z) in enumerate(lp_max_blocks(blocks)):
        if status == 0 and z is not None:
            margins[k] = -value
            best[k] = z[:nu]
    return margins, best


def volume(H: np.ndarray, h: np.ndarray, points: np.ndarray | None = None) -> float:
    """Volume (length in 1-D, area in 2-D) of a bounded polytope; 0 when it has empty interior."""
    pts = vertices(H, h) if points is None else points
    n = H.shape[1]
    if pts.shape[0] <= n:
        return 0.0
    if n == 1:
        return float(np.max(pts) - np.min(pts))
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(pts).volume)
    except QhullError:  # flat point set: no interior
        return 0.0
