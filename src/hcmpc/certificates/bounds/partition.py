"""Explicit composite partition of ``X1`` for linear-quadratic problems (global a priori method).

On a *cell* where every node of :mod:`hcmpc.certificates.formulas.ratios` keeps its
active set, all their optimisers are affine in ``x_k`` and every value and
stage cost is a quadratic form in ``z = (x_k, 1)`` (:mod:`hcmpc.certificates.bounds.laws`).

:func:`explore` covers ``X1`` with such cells by space splitting (the
geometric mpQP algorithm): take a piece ``P`` of ``X1`` (initially all of it),
identify the active sets of every node at an interior point (their
*combination*), take the *region* of ``X1`` where they stay optimal (a *leaf*),
and split ``P`` minus the region into convex pieces by reversing, one at a time,
the region's facets that cut ``P``. The leaves therefore cover ``X1`` by
construction, and on each leaf the laws are the optimisers by KKT sufficiency
(checked again at the leaf's vertices). Active sets are only *identified*
numerically; the laws and the cells come from exact linear algebra on them.

The reversed facets cut the pieces beyond the region, so many pieces meet the
same region; it is built once (a point well inside a known region is located
there without a QP), so there are as many leaves as regions met, not as pieces
(on the 4-D instance of ``benchmarks/certify_hard.py``, seed 3 at ``(20, 2)``:
1187 regions for 5289 pieces).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hcmpc.certificates.bounds.geometry import chebyshev
from hcmpc.certificates.bounds.laws import (
    FEASIBILITY_TOL,
    BudgetExhausted,
    CellEvaluation,
    NodeLaw,
    PartitionError,
    QPData,
    node_law,
)
from hcmpc.certificates.bounds.regions import Leaf, Locator, build_region, fragment_facets

#: leaves are whole regions, each built and bounded once (off: the piece's part of the
#: region, built anew for every piece, as before issue 31; benchmarks compare the two)
REGIONS = True
#: the partition's algorithm, part of a certification's key: a checkpoint's balanced units
#: name cells by the order an exploration finds them, so they are reused only by the same
#: algorithm (bump it with any change to which cells an exploration returns, or in which order)
ALGORITHM = "regions-1"


def algorithm() -> str:
    """What a checkpoint's key records of the partition (:data:`ALGORITHM`, :data:`REGIONS`)."""
    return ALGORITHM if REGIONS else "pieces"

__all__ = ["BudgetExhausted", "CellEvaluation", "Domain", "Frontier", "Leaf", "Partition",
           "PartitionError", "QPData", "explore", "explore_pieces"]


@dataclass
class Partition:
    """The leaves covering ``X1`` for one group of nodes."""

    leaves: list[Leaf]
    nodes: tuple[str, ...]
    pieces: int
    elapsed: float
    slivers: int = 0


def _identify(chain: list[tuple[str, QPData, str | None, int]], x: np.ndarray, nx: int,
              known: dict[tuple, NodeLaw]) -> tuple[tuple, dict[str, NodeLaw]]:
    """The active sets of every node at ``x`` (its *combination*) and their laws.

    ``known`` keeps the law of every combination prefix seen (a node's law depends on its
    own active set and its parent's law), so a combination met again costs only the QPs
    that identify it.
    """
    laws: dict[str, NodeLaw] = {}
    root = np.column_stack([np.eye(nx), np.zeros(nx)])  # theta = x
    z = np.append(x, 1.0)
    key: tuple = ()
    for name, qp, parent, index in chain:
        theta_map = root if parent is None else laws[parent].states[index]
        try:
            active, relaxed = qp.active_set(theta_map @ z)
        except PartitionError as err:
            raise PartitionError(f"node {name}: {err}", x) from err
        key += ((active, relaxed),)
        found = known.get(key)
        if found is None:
            found = known[key] = node_law(qp, qp.law(active), theta_map, relaxed)
        laws[name] = found
    return key, laws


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
    vertices: np.ndarray | None = None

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
        V = cdd_vertices(H, h)
        extent = float(np.max(np.linalg.norm(V, axis=1)))  # X1 in this ball
        return cls(H, h, float(radius0), extent, V)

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
                   max_leaves: int | None = None, known: tuple[Leaf, ...] = ()) -> Frontier:
    """Cover the pieces of ``stack`` (pieces of ``domain``) with leaves, last piece first.

    A leaf is a whole *region*: the domain intersected with the cell of one combination
    of active sets (convex, the laws valid on all of it). A piece meets several regions;
    the one at its centre is built once (vertices, facets, the laws checked at its
    vertices) and the piece minus it is split along the region's facets that cut the
    piece, so the space splitting's cuts fragment the pieces, not the leaves: every
    region is bounded once however many pieces it meets.

    With ``max_leaves``, the exploration stops once that many leaves are found and
    hands back the pieces still on the stack (``rest``, in stack order): the leaves
    and the rest's leaves cover the pieces given, so the work can go on elsewhere
    (:mod:`~hcmpc.certificates.bounds.units`). ``known``: leaves of the same domain and
    chain found elsewhere (by an exploration unit's parent): the pieces they hold are
    split along them, and they are not returned again. Budgets and errors as
    :func:`explore`.
    """
    start = time.perf_counter()
    nx = domain.H.shape[1]
    rng = np.random.default_rng(seed)
    stack = list(stack)
    found = _Regions(domain, chain, known)
    pieces = slivers = 0
    while stack and (max_leaves is None or len(found.leaves) < max_leaves):
        if pieces >= max_pieces or time.perf_counter() - start > time_limit:
            raise BudgetExhausted(f"partition budget exhausted after {pieces} pieces "
                                 f"({len(stack)} pieces left, {time.perf_counter() - start:.1f} s)")
        HP, hP = stack.pop()
        centre, radius = chebyshev(HP, hP)
        pieces += 1
        if radius <= domain.thin:
            slivers += radius > 1e-12 * domain.radius0
            continue  # empty, lower-dimensional or a sliver between nearly equal boundaries
        facets, why = None, ""
        for attempt in range(8):
            # a random point of the inscribed ball when the centre lies in a sliver cell
            x = centre if attempt == 0 else centre + radius * 0.5 * rng.uniform(-1, 1, nx) / np.sqrt(nx)
            try:
                facets = found.facets_at(HP, hP, x, radius, locate=attempt == 0)
                if facets is not None:
                    break
            except _Degenerate as err:  # a degenerate identification: try another point
                why = f": {err.__cause__}"
            slivers += 1
        if facets is None:
            raise PartitionError(f"could not resolve the active sets near x = "
                                 f"{np.round(centre, 9).tolist()} (degenerate problem{why})", centre)
        # P minus the region = union over i of {x in P: row_i x >= rhs_i, row_j x <= rhs_j, j < i}
        Hf, hf = facets
        for i in range(hf.size):
            stack.append((np.vstack([HP, -Hf[i:i + 1], Hf[:i]]),
                          np.concatenate([hP, -hf[i:i + 1], hf[:i]])))
    leaves = found.leaves
    return Frontier(leaves, stack, pieces, slivers)


class _Degenerate(Exception):
    """A region or fragment could not be built at a point (its ``__cause__`` says why)."""


class _Regions:
    """The regions an exploration found, by combination, and what finds them again."""

    def __init__(self, domain: Domain, chain: list, known: tuple[Leaf, ...] = ()) -> None:
        self.domain, self.chain = domain, chain
        self.leaves: list[Leaf] = []
        self.regions: dict[tuple, Leaf | None] = {}  # None: thinner than ``thin``
        self.known: dict[tuple, NodeLaw] = {}
        self.located = Locator()
        for leaf in known:
            self.regions[leaf.key] = leaf
            self.located.add(leaf)

    def facets_at(self, HP: np.ndarray, hP: np.ndarray, x: np.ndarray, radius: float,
                  locate: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """The facets to split the piece along, of the region at ``x`` (None: a sliver).

        ``locate``: a region found already that holds ``x`` well inside (a ball of a tenth
        of the piece's) is taken without a QP. :data:`REGIONS` off: the leaf is the
        piece's part of the region, built anew for every piece (the code before issue 31).
        """
        domain = self.domain
        region = self.located.find(x, 0.1 * radius) if locate and REGIONS else None
        if region is not None:
            try:
                facets = fragment_facets(HP, hP, region, x, radius, domain)
            except PartitionError:
                facets = None  # a degenerate fragment: identify the region at x instead
            if facets is not None:
                return facets
        # an infeasible node is the problem's failure, not a degeneracy: raised as is
        key, laws = _identify(self.chain, x, domain.H.shape[1], self.known)
        try:
            if not REGIONS:
                leaf = build_region(domain, self.chain, laws, key, rows=(HP, hP))
                if leaf is not None:
                    self.leaves.append(leaf)
                    return leaf.cut_rows()
                return None
            if key not in self.regions:
                region = self.regions[key] = build_region(domain, self.chain, laws, key)
                if region is not None:
                    self.leaves.append(region)
                    self.located.add(region)
            region = self.regions[key]
            return None if region is None else fragment_facets(HP, hP, region, x, radius,
                                                                domain)
        except PartitionError as err:
            raise _Degenerate() from err
