"""The regions of the global method's partition: cells of one combination of active sets.

A *region* is the domain (``X1`` or a part of it) intersected with the set where every
node of a chain keeps the law of its identified active set: convex, its laws checked at
its vertices (:func:`check_vertices`), so they hold on all of it.
:func:`~hcmpc.certificates.bounds.partition.explore_pieces` builds each region once
(:func:`build_region`) and splits every piece it meets along the region's facets that cut
the piece (:func:`fragment_facets`); :class:`Locator` finds a known region holding a point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hcmpc.certificates.bounds.geometry import chebyshev, facet_rows
from hcmpc.certificates.bounds.geometry import simplices as triangulate
from hcmpc.certificates.bounds.laws import (
    FEASIBILITY_TOL,
    VERTEX_TOL,
    NodeLaw,
    PartitionError,
    validity_rows,
)

if TYPE_CHECKING:
    from hcmpc.certificates.bounds.partition import Domain

__all__ = ["Leaf", "Locator", "build_region", "cell_rows", "check_vertices",
           "fragment_facets", "polytope"]


@dataclass(frozen=True)
class Leaf:
    """A cell of the partition: ``H x <= h``, its vertices and laws."""

    H: np.ndarray
    h: np.ndarray
    vertices: np.ndarray
    laws: dict[str, NodeLaw]
    contains_origin: bool
    scale: float = 1.0
    #: the combination of active sets it is the region of (every node's, in chain order)
    key: tuple = ()
    #: the rows of ``H`` that are cell rows, not the domain's (those that cut a piece)
    cuts: tuple[int, ...] = ()

    def cut_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Its facets that are cell rows (:attr:`cuts`): what splits a piece that meets it."""
        rows = list(self.cuts)
        return self.H[rows], self.h[rows]

    def simplices(self) -> list[np.ndarray]:
        """Simplices (vertex arrays) covering the leaf, or its facets away from 0.

        A leaf containing the origin has homogeneous laws (they vanish at 0), so
        every ratio is constant along rays from 0 there: its extremes over the
        leaf are those over the facets that do not contain the origin. Computed
        once per leaf (kept with it, also when it is pickled to another worker).
        """
        if "_simplices" not in self.__dict__:
            self.__dict__["_simplices"] = self._simplices()
        return list(self.__dict__["_simplices"])

    def _simplices(self) -> list[np.ndarray]:
        V = self.vertices
        if not self.contains_origin:
            return [V[idx] for idx in triangulate(V)]
        out = []
        scale = self.scale
        for row, rhs in zip(self.H, self.h):
            if rhs <= 1e-9 * scale:
                continue  # the facet passes through the origin
            on = np.abs(V @ row - rhs) <= 1e-8 * scale
            pts = V[on]
            if pts.shape[0] < V.shape[1]:
                continue  # not a facet (a redundant row touching at lower dimension)
            out += [pts[idx] for idx in triangulate(pts)]
        return out


def cell_rows(chain, laws: dict[str, NodeLaw], nx: int,
               radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The cell where every node keeps its law, as normalised rows ``H x <= h``.

    Rows whose hyperplane lies farther than ``2 radius + 1`` from the origin
    cannot cut the domain (inside the ball of that radius) and are dropped, so
    that every tolerance can be relative to the domain's size.
    """
    parts = [validity_rows(laws[name], magnitudes=True) for name, *_ in chain]
    rows = np.vstack([p[0] for p in parts])
    size = np.concatenate([p[1] for p in parts])
    # the rows of a node that was only feasible within the tolerance get that slack
    slack = np.concatenate([np.full(p[0].shape[0], FEASIBILITY_TOL if laws[name].relaxed else 0.0)
                            for p, (name, *_) in zip(parts, chain)])
    H, h = rows[:, :nx], -rows[:, nx]
    norms = np.linalg.norm(H, axis=1)
    # rows that vanish up to round-off of their terms hold identically (weakly active rows)
    noise = 1e-10 * np.maximum(size, 1e-300)
    flat = norms <= noise
    if np.any(h[flat] < -noise[flat] * (1.0 + radius)):
        raise PartitionError("an identified active set is not optimal anywhere (degenerate)")
    H, h, slack = H[~flat] / norms[~flat, None], h[~flat] / norms[~flat], slack[~flat]
    if np.any(h < -(radius + 1.0)):
        raise PartitionError("an identified active set is not optimal on the domain (degenerate)")
    near = h <= 2.0 * radius + 1.0
    return H[near], h[near] + slack[near] * (1.0 + radius)


class Locator:
    """The regions (leaves) found so far, to find one that holds a point well inside it.

    Their rows are kept stacked in one buffer grown by doubling, so adding a region
    copies its own rows only (amortised), not every region's again.
    """

    def __init__(self) -> None:
        self.leaves: list[Leaf] = []
        self._rows = np.zeros((0, 0))
        self._starts: list[int] = []
        self._used = 0

    def add(self, leaf: Leaf) -> None:
        rows = np.column_stack([leaf.H, leaf.h])
        if self._used + rows.shape[0] > self._rows.shape[0]:
            grown = np.empty((max(2 * self._rows.shape[0], self._used + rows.shape[0]),
                              rows.shape[1]))
            if self._used:
                grown[: self._used] = self._rows[: self._used]
            self._rows = grown
        self._rows[self._used: self._used + rows.shape[0]] = rows
        self._starts.append(self._used)
        self._used += rows.shape[0]
        self.leaves.append(leaf)

    def find(self, x: np.ndarray, clearance: float) -> Leaf | None:
        """The region (first found) in which the ball of ``clearance`` around ``x`` lies."""
        if not self.leaves:
            return None
        rows = self._rows[: self._used]
        inside = np.minimum.reduceat(rows[:, -1] - rows[:, :-1] @ x, self._starts)
        hits = np.nonzero(inside >= clearance)[0]
        return self.leaves[int(hits[0])] if hits.size else None


def build_region(domain: Domain, chain, laws: dict[str, NodeLaw], key: tuple,
                 rows: tuple[np.ndarray, np.ndarray] | None = None) -> Leaf | None:
    """The region of ``laws`` in the domain (None when it is thinner than ``domain.thin``).

    Its laws are checked at its vertices, so they hold on every piece of it. ``rows``: the
    region within these rows (a piece of the domain) instead.
    """
    HC, hC = cell_rows(chain, laws, domain.H.shape[1], domain.extent)
    if domain.vertices is not None:  # rows that hold on the whole domain do not cut it
        reach = np.any(domain.vertices @ HC.T > hC - 1e-9 * domain.scale, axis=0)
        HC, hC = HC[reach], hC[reach]
    H0, h0 = (domain.H, domain.h) if rows is None else rows
    H, h = np.vstack([H0, HC]), np.concatenate([h0, hC])
    inner, r_cell = chebyshev(H, h)
    if r_cell <= domain.thin:
        return None
    vertices, irredundant = polytope(H, h, inner, domain.scale)
    check_vertices(laws, vertices)
    Hk, hk = H[irredundant], h[irredundant]
    contains_origin = bool(np.all(hk >= -1e-12 * domain.scale))
    cuts = tuple(j for j, i in enumerate(irredundant) if i >= H0.shape[0])
    return Leaf(Hk, hk, vertices, laws, contains_origin, domain.scale, key, cuts)


def fragment_facets(HP: np.ndarray, hP: np.ndarray, region: Leaf, x: np.ndarray,
                     radius: float, domain: Domain) -> tuple[np.ndarray, np.ndarray] | None:
    """The region's facets that cut the piece ``HP x <= hP`` (None: they meet in a sliver).

    ``x`` (a point of the piece whose ball of ``radius`` lies in the piece, or one within
    it) is the interior point when it lies well inside the region too; else the LP finds one.
    """
    HR, hR = region.cut_rows()
    H, h = np.vstack([HP, HR]), np.concatenate([hP, hR])
    clearance = float(np.min(h - H @ x))
    if clearance >= 0.1 * radius and clearance > domain.thin:
        inner = x
    else:
        inner, clearance = chebyshev(H, h)
        if clearance <= domain.thin:
            return None
    _, cut = polytope(H, h, inner, domain.scale, first=HP.shape[0])
    return H[cut], h[cut]


def polytope(H: np.ndarray, h: np.ndarray, inner: np.ndarray, scale: float,
              first: int = 0) -> tuple[np.ndarray, list[int]]:
    """Vertices and irredundant rows (from row ``first`` on) of ``H x <= h`` (``inner`` an
    interior point).

    ``scale`` (``1 +`` the radius of a ball around 0 containing the domain) makes
    the vertex tolerances relative.
    """
    from scipy.spatial import HalfspaceIntersection, QhullError
    if H.shape[1] == 1:
        a = H[:, 0]
        bounds = h / np.where(a == 0.0, np.inf, a)
        lower = np.where(a < 0, bounds, -np.inf)
        upper = np.where(a > 0, bounds, np.inf)
        irredundant = sorted({int(np.argmax(lower)), int(np.argmin(upper))})
        return (np.array([[float(np.max(lower))], [float(np.min(upper))]]),
                [i for i in irredundant if i >= first])
    try:
        vertices = HalfspaceIntersection(np.column_stack([H, -h]), inner).intersections
    except QhullError:  # a thin polytope: cddlib's double description instead
        from hcmpc.sets._polyhedra import vertices as cdd_vertices

        vertices = cdd_vertices(H, h)
    return vertices, facet_rows(H, h, vertices, scale, first)


def check_vertices(laws: dict[str, NodeLaw], vertices: np.ndarray) -> None:
    """KKT feasibility of every node's law at every vertex (so on the whole convex leaf)."""
    Z = np.column_stack([vertices, np.ones(vertices.shape[0])])
    for name, nl in laws.items():
        rows, size = validity_rows(nl, magnitudes=True)  # type: ignore[misc]
        values = rows @ Z.T
        allowed = (VERTEX_TOL * (1.0 + size))[:, None]
        worst = float(np.max(values - allowed)) if values.size else 0.0
        if worst > 0.0:
            i = int(np.argmax(np.max(values - allowed, axis=1)))
            raise PartitionError(f"node {name}: the KKT law is violated by {values[i].max():.3g} "
                                 f"(terms of size {size[i]:.3g}) at a vertex of its cell "
                                 "(numerical)")
