"""Explicit composite partition of ``X1`` for linear-quadratic problems (global a priori method).

On a *cell* where every node of :mod:`hcmpc.certificates.formulas.ratios` keeps its
active set, all their optimisers are affine in ``x_k`` and every value and
stage cost is a quadratic form in ``z = (x_k, 1)`` (:mod:`hcmpc.certificates.bounds.laws`).

:func:`explore` covers ``X1`` with such cells by space splitting (the
geometric mpQP algorithm): take a piece ``P`` of ``X1`` (initially all of it),
identify the active sets of every node at an interior point, intersect ``P``
with the cell where they stay optimal (a *leaf*), and split ``P`` minus the
leaf into convex pieces by reversing the leaf's facets one at a time. The
leaves therefore cover ``X1`` by construction, and on each leaf the laws are
the optimisers by KKT sufficiency (checked again at the leaf's vertices).
Active sets are only *identified* numerically; the laws and the cells come
from exact linear algebra on them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.bounds.geometry import chebyshev, facet_rows, pulling_simplices
from hcmpc.certificates.bounds.laws import (
    FEASIBILITY_TOL,
    VERTEX_TOL,
    BudgetExhausted,
    CellEvaluation,
    NodeLaw,
    PartitionError,
    QPData,
    node_law,
    validity_rows,
)

__all__ = ["BudgetExhausted", "CellEvaluation", "Domain", "Frontier", "Leaf", "Partition",
           "PartitionError", "QPData", "explore", "explore_pieces"]


@dataclass(frozen=True)
class Leaf:
    """A cell of the partition: ``H x <= h``, its vertices and laws."""

    H: np.ndarray
    h: np.ndarray
    vertices: np.ndarray
    laws: dict[str, NodeLaw]
    contains_origin: bool
    scale: float = 1.0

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
            return [V[idx] for idx in pulling_simplices(V)]
        out = []
        scale = self.scale
        for row, rhs in zip(self.H, self.h):
            if rhs <= 1e-9 * scale:
                continue  # the facet passes through the origin
            on = np.abs(V @ row - rhs) <= 1e-8 * scale
            pts = V[on]
            if pts.shape[0] < V.shape[1]:
                continue  # not a facet (a redundant row touching at lower dimension)
            out += [pts[idx] for idx in pulling_simplices(pts)]
        return out


@dataclass
class Partition:
    """The leaves covering ``X1`` for one group of nodes."""

    leaves: list[Leaf]
    nodes: tuple[str, ...]
    pieces: int
    elapsed: float
    slivers: int = 0


def _identify(chain: list[tuple[str, QPData, str | None, int]], x: np.ndarray,
              nx: int) -> dict[str, NodeLaw]:
    laws: dict[str, NodeLaw] = {}
    root = np.column_stack([np.eye(nx), np.zeros(nx)])  # theta = x
    z = np.append(x, 1.0)
    for name, qp, parent, index in chain:
        theta_map = root if parent is None else laws[parent].states[index]
        theta = theta_map @ z
        try:
            active, relaxed = qp.active_set(theta)
        except PartitionError as err:
            raise PartitionError(f"node {name}: {err}", x) from err
        laws[name] = node_law(qp, qp.law(active), theta_map, relaxed)
    return laws


def _cell_rows(chain, laws: dict[str, NodeLaw], nx: int,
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


@dataclass(frozen=True)
class Domain:
    """What every piece of one domain is explored relative to (its size and tolerances).

    ``radius0`` is the domain's inscribed radius, ``extent`` the radius of a ball around
    the origin containing it, ``scale = 1 + extent``; pieces and cells thinner than
    ``thin`` are covered by continuity: each of their points is within it of a
    neighbouring leaf (nearly coincident region boundaries, or a lower-dimensional cell
    widened by the feasibility tolerance).
    """

    H: np.ndarray
    h: np.ndarray
    radius0: float
    extent: float

    @classmethod
    def of(cls, H0: np.ndarray, h0: np.ndarray) -> Domain:
        """The domain ``{x : H0 x <= h0}`` with normalised rows.

        Raises
        ------
        PartitionError
            The domain has an empty interior.
        """
        from hcmpc.sets._polyhedra import vertices as cdd_vertices

        norms = np.linalg.norm(H0, axis=1)
        H, h = H0 / norms[:, None], h0 / norms
        _, radius0 = chebyshev(H, h)
        if radius0 <= 0:
            raise PartitionError("the domain X1 has an empty interior")
        extent = float(np.max(np.linalg.norm(cdd_vertices(H, h), axis=1)))  # X1 in this ball
        return cls(H, h, float(radius0), extent)

    @property
    def scale(self) -> float:
        return 1.0 + self.extent

    @property
    def thin(self) -> float:
        return max(1e-8 * self.radius0, 4.0 * FEASIBILITY_TOL * self.scale)


@dataclass
class Frontier:
    """What :func:`explore_pieces` found: leaves, the pieces left unexplored, its counts."""

    leaves: list[Leaf]
    rest: list[tuple[np.ndarray, np.ndarray]]
    pieces: int
    slivers: int


def explore(H0: np.ndarray, h0: np.ndarray, chain: list[tuple[str, QPData, str | None, int]],
            max_pieces: int = 20000, time_limit: float = 600.0,
            seed: int = 0) -> Partition:
    """Cover ``{x : H0 x <= h0}`` with leaves on which every node of ``chain`` is affine.

    Parameters
    ----------
    H0, h0 : ndarray
        The domain (``X1``), bounded and full-dimensional.
    chain : list of (name, QPData, parent, index)
        Nodes in solve order; ``parent`` None means the node is solved at ``x``.
    max_pieces, time_limit : budget
        Exceeding either raises :class:`PartitionError` (the cover is incomplete).

    Raises
    ------
    PartitionError
        A node's QP has no optimum at some state of the domain (``.state``), the
        active sets cannot be resolved, or the budget is exhausted.
    """
    start = time.perf_counter()
    domain = Domain.of(H0, h0)
    found = explore_pieces(domain, [(domain.H, domain.h)], chain, max_pieces, time_limit, seed)
    return Partition(found.leaves, tuple(name for name, *_ in chain), found.pieces,
                     time.perf_counter() - start, found.slivers)


def explore_pieces(domain: Domain, stack: list[tuple[np.ndarray, np.ndarray]],
                   chain: list[tuple[str, QPData, str | None, int]], max_pieces: int = 20000,
                   time_limit: float = 600.0, seed: int = 0,
                   max_leaves: int | None = None) -> Frontier:
    """Cover the pieces of ``stack`` (pieces of ``domain``) with leaves, last piece first.

    With ``max_leaves``, the exploration stops once that many leaves are found and
    hands back the pieces still on the stack (``rest``, in stack order): the leaves
    and the rest's leaves cover the pieces given, so the work can go on elsewhere
    (:mod:`~hcmpc.certificates.bounds.units`). Budgets and errors as :func:`explore`.
    """
    start = time.perf_counter()
    nx = domain.H.shape[1]
    rng = np.random.default_rng(seed)
    stack = list(stack)
    leaves: list[Leaf] = []
    pieces = slivers = 0
    radius0, extent, scale, thin = domain.radius0, domain.extent, domain.scale, domain.thin
    while stack and (max_leaves is None or len(leaves) < max_leaves):
        if pieces >= max_pieces or time.perf_counter() - start > time_limit:
            raise BudgetExhausted(f"partition budget exhausted after {pieces} pieces "
                                 f"({len(stack)} pieces left, {time.perf_counter() - start:.1f} s)")
        HP, hP = stack.pop()
        centre, radius = chebyshev(HP, hP)
        pieces += 1
        if radius <= thin:
            slivers += radius > 1e-12 * radius0
            continue  # empty, lower-dimensional or a sliver between nearly equal boundaries
        leaf, why = None, ""
        for attempt in range(8):
            # a random point of the inscribed ball when the centre lies in a sliver cell
            x = centre if attempt == 0 else centre + radius * 0.5 * rng.uniform(-1, 1, nx) / np.sqrt(nx)
            laws = _identify(chain, x, nx)
            try:
                HC, hC = _cell_rows(chain, laws, nx, extent)
                H, h = np.vstack([HP, HC]), np.concatenate([hP, hC])
                inner, r_leaf = chebyshev(H, h)
                if r_leaf > thin:
                    leaf = _make_leaf(H, h, inner, laws, HP.shape[0], scale)
                    break
            except PartitionError as err:  # a degenerate identification: try another point
                why = f": {err}"
            slivers += 1
        if leaf is None:
            raise PartitionError(f"could not resolve the active sets near x = "
                                 f"{np.round(centre, 9).tolist()} (degenerate problem{why})", centre)
        cell, facets = leaf
        leaves.append(cell)
        # P minus the leaf = union over i of {x in P: row_i x >= rhs_i, row_j x <= rhs_j, j < i}
        Hf, hf = facets
        for i in range(hf.size):
            stack.append((np.vstack([HP, -Hf[i:i + 1], Hf[:i]]),
                          np.concatenate([hP, -hf[i:i + 1], hf[:i]])))
    return Frontier(leaves, stack, pieces, slivers)


def _make_leaf(H: np.ndarray, h: np.ndarray, inner: np.ndarray, laws: dict[str, NodeLaw],
               n_piece_rows: int, scale: float) -> tuple[Leaf, tuple[np.ndarray, np.ndarray]]:
    """The leaf ``H x <= h`` (vertices, irredundant rows) and its cell facets to split along.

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
        vertices = np.array([[float(np.max(lower))], [float(np.min(upper))]])
    else:
        try:
            vertices = HalfspaceIntersection(np.column_stack([H, -h]), inner).intersections
        except QhullError:  # a thin leaf: cddlib's double description instead
            from hcmpc.sets._polyhedra import vertices as cdd_vertices

            vertices = cdd_vertices(H, h)
        irredundant = facet_rows(H, h, vertices, scale)
    Hk, hk = H[irredundant], h[irredundant]
    _check_vertices(laws, vertices)
    contains_origin = bool(np.all(hk >= -1e-12 * scale))
    cell_rows = [i for i in irredundant if i >= n_piece_rows]
    return Leaf(Hk, hk, vertices, laws, contains_origin, scale), (H[cell_rows], h[cell_rows])


def _check_vertices(laws: dict[str, NodeLaw], vertices: np.ndarray) -> None:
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
