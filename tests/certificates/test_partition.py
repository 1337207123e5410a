"""The global method's partition: whole regions, each once, covering X1 (issue 31).

:func:`~hcmpc.certificates.bounds.partition.explore` returns one leaf per combination of
active sets (the region of the domain where every node keeps its law), however many
pieces of the space splitting meet it. Checked here against what the splitting must
give: the leaves cover the domain, every leaf's laws are the QPs' optimisers on it
(solved independently, by DAQP at sampled points), and no combination repeats.
"""

from __future__ import annotations

import time

import daqp
import numpy as np
import pytest
from independent import Case, build_problem

from hcmpc.certificates.bounds import partition
from hcmpc.certificates.bounds.units import _chain
from hcmpc.certificates.evidence.global_ import GlobalBudget, _context
from hcmpc.certificates.formulas.ratios import ratio_set

CASES = [Case(7, 2, 1, 4, 2, "cis"), Case(5, 3, 1, 4, 2, "polytope")]


def _explored(case: Case):
    problem = build_problem(case)
    ratios = {k: v for k, v in ratio_set(problem.N, problem.Ntilde).items()
              if k in ("rdp", "implicit_alpha")}
    ctx = _context(problem, ratios, GlobalBudget(), time.time() + 600)
    H, h = ctx.parts[0]
    out = []
    for group_nodes, _ in ctx.groups:
        chain = _chain(ctx, group_nodes)
        out.append((chain, partition.explore(H, h, chain)))
    return H, h, out


@pytest.fixture(scope="module", params=CASES, ids=[c.label for c in CASES])
def explored(request):
    return _explored(request.param)


def _samples(H: np.ndarray, h: np.ndarray, n: int, seed: int = 0,
             spread: float = 0.3) -> np.ndarray:
    """Points of ``H x <= h``: random convex combinations of its vertices, and the vertices."""
    from hcmpc.sets._polyhedra import vertices

    V = vertices(H, h)
    w = np.random.default_rng(seed).dirichlet(np.full(V.shape[0], spread), size=n)
    return np.vstack([w @ V, V])


def test_every_combination_is_one_leaf(explored):
    _, _, groups = explored
    for _, part in groups:
        keys = [leaf.key for leaf in part.leaves]
        assert keys and len(set(keys)) == len(keys)
        assert part.pieces >= len(part.leaves)


def test_the_leaves_cover_the_domain(explored):
    H, h, groups = explored
    X = _samples(H, h, 400)
    for _, part in groups:
        scale = part.leaves[0].scale
        inside = np.zeros(X.shape[0], dtype=bool)
        for leaf in part.leaves:
            inside |= np.all(X @ leaf.H.T <= leaf.h + 1e-7 * scale, axis=1)
        assert np.all(inside), X[~inside][:3]


def test_the_laws_are_the_optimisers_where_a_leaf_holds_them(explored):
    """At sampled states of each leaf, every node's law gives DAQP's optimiser."""
    H, h, groups = explored
    X = _samples(H, h, 400, seed=1, spread=1.0)
    for chain, part in groups:
        scale = part.leaves[0].scale
        checked = 0
        for leaf in part.leaves:
            mine = X[np.all(X @ leaf.H.T <= leaf.h - 1e-6 * scale, axis=1)]
            for x in mine[:20]:
                z = np.append(x, 1.0)
                for name, qp, _, _ in chain:
                    law = leaf.laws[name]
                    theta = law.theta @ z
                    v, _, flag, _ = daqp.solve(qp.H, qp.F @ theta, qp.A, qp.b + qp.s @ theta,
                                               np.full(qp.b.size, -1e30))
                    assert flag == 1
                    assert np.allclose(law.v @ z, v, atol=1e-6 * (1 + np.abs(v).max()))
                checked += 1
        assert checked > 10


def test_a_combination_met_again_reuses_its_laws():
    """The laws of a combination prefix are computed once and shared by its regions."""
    *_, groups = _explored(CASES[0])
    for _, part in groups:
        by_key: dict = {}
        for leaf in part.leaves:
            for i, name in enumerate(leaf.laws):  # in chain order, as the key
                by_key.setdefault((name, leaf.key[: i + 1]), set()).add(id(leaf.laws[name]))
        assert all(len(ids) == 1 for ids in by_key.values())


@pytest.mark.parametrize("dim", [2, 3, 4, 6])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_triangulation_tiles_the_hull(dim, seed):
    """Every point of the hull lies in a simplex, and the simplices' volumes add up to it."""
    from scipy.spatial import ConvexHull

    from hcmpc.certificates.bounds.geometry import simplices

    rng = np.random.default_rng(seed)
    points = rng.normal(size=(4 * dim + 3, dim))
    if seed == 2:  # cospherical and duplicated points: Qhull's hard cases
        points /= np.linalg.norm(points, axis=1)[:, None]
        points = np.vstack([points, points[:3]])
    tiles = simplices(points)
    volume = sum(abs(np.linalg.det(points[s[1:]] - points[s[0]])) for s in tiles)
    volume /= float(np.prod(np.arange(1, dim + 1)))
    assert volume == pytest.approx(ConvexHull(points).volume, rel=1e-9)
    inside = points[rng.integers(0, points.shape[0], 200)]
    weights = rng.dirichlet(np.ones(3), size=200)
    trial = (weights[:, :1] * inside + weights[:, 1:2] * np.roll(inside, 1, axis=0)
             + weights[:, 2:] * np.roll(inside, 2, axis=0))
    for x in trial:
        found = False
        for s in tiles:
            b = np.linalg.solve(np.vstack([points[s].T, np.ones(dim + 1)]), np.append(x, 1.0))
            if np.all(b >= -1e-9):
                found = True
                break
        assert found, x


def test_a_flat_point_set_is_triangulated_in_its_own_affine_hull():
    from hcmpc.certificates.bounds.geometry import simplices

    square = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1], [0.5, 0.5, 1]], float)
    tiles = simplices(square)
    area = sum(0.5 * abs(np.linalg.det((square[s[1:]] - square[s[0]])[:, :2])) for s in tiles)
    assert area == pytest.approx(1.0)


def test_known_regions_are_not_returned_again(explored):
    """An exploration that knows every region (an exploration unit's lineage) finds none anew."""
    H, h, groups = explored
    domain = partition.Domain.of(H, h)
    for chain, part in groups:
        again = partition.explore_pieces(domain, [(domain.H, domain.h)], chain,
                                         known=tuple(part.leaves))
        assert again.leaves == []
        assert again.pieces >= 1


def test_the_partition_algorithm_is_part_of_the_checkpoint_key(monkeypatch):
    """Balanced units name cells by the order an exploration finds them: a checkpoint of
    another partition algorithm must not be reused."""
    problem = build_problem(CASES[0])
    ratios = {k: v for k, v in ratio_set(problem.N, problem.Ntilde).items() if k == "rdp"}
    now = _context(problem, ratios, GlobalBudget(), time.time() + 60).key
    monkeypatch.setattr(partition, "REGIONS", False)
    assert _context(problem, ratios, GlobalBudget(), time.time() + 60).key != now


def test_a_leaf_per_piece_covers_the_domain_with_more_leaves(monkeypatch):
    """``partition.REGIONS`` off (a leaf per piece, as before issue 31; benchmarks compare
    the two): the leaves still cover the domain, as fragments of the same regions."""
    H, h, regions = _explored(CASES[1])
    monkeypatch.setattr(partition, "REGIONS", False)
    _, _, pieces = _explored(CASES[1])
    X = _samples(H, h, 300)
    for (_, by_region), (_, by_piece) in zip(regions, pieces):
        assert len(by_piece.leaves) >= len(by_region.leaves)
        assert {leaf.key for leaf in by_piece.leaves} == {leaf.key for leaf in by_region.leaves}
        scale = by_piece.leaves[0].scale
        inside = np.zeros(X.shape[0], dtype=bool)
        for leaf in by_piece.leaves:
            inside |= np.all(X @ leaf.H.T <= leaf.h + 1e-7 * scale, axis=1)
        assert np.all(inside)


def test_the_locator_finds_the_region_holding_a_ball():
    """Regions added one by one (the buffer grows past its first sizes) are all found."""
    from hcmpc.certificates.bounds.regions import Leaf, Locator

    located = Locator()
    boxes = []
    for i in range(40):  # unit squares side by side along x
        H = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        h = np.array([i + 1.0, -float(i), 1.0, 0.0])
        boxes.append(Leaf(H, h, np.zeros((0, 2)), {}, False, key=(i,)))
        located.add(boxes[-1])
    assert located.find(np.array([0.5, 0.5]), 0.4).key == (0,)
    assert located.find(np.array([37.5, 0.5]), 0.4).key == (37,)
    assert located.find(np.array([37.95, 0.5]), 0.1) is None  # too close to a facet
    assert located.find(np.array([50.0, 0.5]), 0.0) is None
