"""Explicit composite partition of ``X1`` for linear-quadratic problems (global a priori method).

Every problem a certificate reads is a strictly convex parametric QP (the
condensed QP of :mod:`hcmpc.solvers.condensed`, parametric in its initial
state ``theta``). On a critical region with active set ``A`` the KKT system

.. math:: H v + F\\theta + A_{\\mathcal A}^\\top \\mu = 0, \\qquad
          A_{\\mathcal A} v = b_{\\mathcal A} + s_{\\mathcal A}\\theta

makes ``v`` and ``mu`` affine in ``theta`` (Bemporad et al., the paper's a
priori example); the region is where the inactive rows stay feasible and
``mu >= 0``. The nodes of :mod:`hcmpc.certificates.ratios` are solved at
states of other nodes' optimisers, so on a *cell* where every node keeps its
active set all their optimisers are affine in ``x_k``, and every value and
stage cost is a quadratic form in ``z = (x_k, 1)``.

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
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from hcmpc.problem import OptimalControlProblem
from hcmpc.solvers.condensed import condense

#: activity threshold on multipliers, relative to their scale
ACTIVE_TOL = 1e-9
#: primal/dual feasibility tolerance of the laws at a leaf's vertices, relative
VERTEX_TOL = 1e-7
#: constraint slack allowed to the problems (the tolerance X1's invariance is checked with)
FEASIBILITY_TOL = 1e-8


class PartitionError(Exception):
    """The partition could not be completed (infeasible node, degeneracy or budget)."""

    def __init__(self, message: str, state: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.state = state


# ----------------------------------------------------------------------------- QP data
@dataclass(frozen=True, eq=False)
class QPData:
    """One condensed QP with every inequality as a row ``A v <= b + s theta``."""

    name: str
    H: np.ndarray
    F: np.ndarray
    Y: np.ndarray
    A: np.ndarray
    b: np.ndarray
    s: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Psi: np.ndarray
    Theta: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    laws: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, problem: OptimalControlProblem) -> QPData:
        qp = condense(problem)
        n, nx = qp.n_var, problem.nx
        N, nu = problem.N, problem.nu
        eye = np.eye(n)
        keep_u, keep_l = np.isfinite(qp.ub), np.isfinite(qp.lb)
        A = np.vstack([eye[keep_u], -eye[keep_l], qp.G])
        b = np.concatenate([qp.ub[keep_u], -qp.lb[keep_l], qp.w])
        s = np.vstack([np.zeros((int(keep_u.sum() + keep_l.sum()), nx)), qp.S])
        Psi = getattr(qp, "Psi", None)
        Theta = getattr(qp, "Theta", None)
        if Psi is None or Theta is None:  # plain condensing: v is the input sequence
            Psi = np.zeros((N, nu, nx))
            Theta = np.zeros((N, nu, n))
            for j in range(N):
                Theta[j][:, j * nu:(j + 1) * nu] = np.eye(nu)
        cost = problem.cost
        return cls(problem.name, qp.H, qp.F, qp.Y, A, b, s, qp.Phi, qp.Gamma, np.asarray(Psi),
                   np.asarray(Theta), cost.Q, cost.R)  # type: ignore[attr-defined]

    def active_set(self, theta: np.ndarray) -> tuple[tuple[int, ...], bool]:
        """Active rows of the optimum at ``theta`` (DAQP, multipliers above the threshold).

        The flag says whether the constraints had to be relaxed by
        :data:`FEASIBILITY_TOL` to be feasible at ``theta``: ``X1`` is control
        invariant only up to its check's tolerance, so a state on its boundary
        may need that slack.
        """
        import daqp

        rhs = self.b + self.s @ theta
        lower = np.full(rhs.size, -1e30)
        _, _, flag, info = daqp.solve(self.H, self.F @ theta, self.A, rhs, lower,
                                      primal_tol=1e-12, dual_tol=1e-12)
        relaxed = flag == -1
        if relaxed:
            _, _, flag, info = daqp.solve(self.H, self.F @ theta, self.A,
                                          rhs + FEASIBILITY_TOL * (1.0 + np.abs(rhs)), lower,
                                          primal_tol=1e-12, dual_tol=1e-12)
        if flag != 1:
            raise PartitionError(f"{self.name} has no optimum at {np.round(theta, 9).tolist()} "
                                 f"(DAQP exitflag {flag})", theta)
        lam = np.asarray(info["lam"], dtype=float)
        scale = max(1.0, float(np.max(np.abs(lam)))) if lam.size else 1.0
        return tuple(int(i) for i in np.nonzero(lam > ACTIVE_TOL * scale)[0]), relaxed

    def law(self, active: tuple[int, ...]) -> Law:
        """KKT law of ``active`` (cached); dependent active rows are kept as inactive rows."""
        found = self.laws.get(active)
        if found is None:
            found = self.laws[active] = _kkt_law(self, active)
        return found


@dataclass(frozen=True)
class Law:
    """``v = Lv theta + lv`` and ``mu = Lm theta + lm`` on the rows ``kept``."""

    Lv: np.ndarray
    lv: np.ndarray
    Lm: np.ndarray
    lm: np.ndarray
    kept: np.ndarray
    inactive: np.ndarray


def _kkt_law(qp: QPData, active: tuple[int, ...]) -> Law:
    n, nx = qp.H.shape[0], qp.F.shape[1]
    kept: list[int] = []
    for r in active:  # a linearly independent subset (LICQ may fail at degenerate vertices)
        if np.linalg.matrix_rank(qp.A[kept + [r]], tol=1e-10) == len(kept) + 1:
            kept.append(r)
    m = len(kept)
    GA = qp.A[kept]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = qp.H
    K[:n, n:] = GA.T
    K[n:, :n] = GA
    rhs_theta = np.vstack([-qp.F, qp.s[kept]])
    rhs_const = np.concatenate([np.zeros(n), qp.b[kept]])
    sol = np.linalg.solve(K, np.column_stack([rhs_theta, rhs_const]))
    inactive = np.setdiff1d(np.arange(qp.A.shape[0]), np.array(kept, dtype=int))
    return Law(sol[:n, :nx], sol[:n, nx], sol[n:, :nx], sol[n:, nx], np.array(kept, dtype=int),
               inactive)


# ----------------------------------------------------------------------------- cell algebra
def _hom(M: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Affine map ``M x + c`` as a matrix on ``z = (x, 1)``."""
    return np.column_stack([M, c])


@dataclass(frozen=True)
class NodeLaw:
    """A node's optimiser on a cell, as affine maps of ``z = (x_k, 1)``."""

    theta: np.ndarray  # (nx, nx+1)
    v: np.ndarray  # (n_var, nx+1)
    states: np.ndarray  # (N+1, nx, nx+1)
    inputs: np.ndarray  # (N, nu, nx+1)
    qp: QPData
    law: Law
    relaxed: bool = False  # identified with the constraints relaxed by FEASIBILITY_TOL

    def value_form(self) -> np.ndarray:
        qp, V, T = self.qp, self.v, self.theta
        P = 0.5 * V.T @ qp.H @ V + T.T @ qp.F.T @ V + T.T @ qp.Y @ T
        return 0.5 * (P + P.T)

    def stage_form(self, n: int) -> np.ndarray:
        X, U = self.states[n], self.inputs[n]
        P = X.T @ self.qp.Q @ X + U.T @ self.qp.R @ U
        return 0.5 * (P + P.T)


def node_law(qp: QPData, law: Law, theta: np.ndarray, relaxed: bool = False) -> NodeLaw:
    V = law.Lv @ theta
    V[:, -1] += law.lv
    states = np.einsum("jab,bc->jac", qp.Phi, theta) + np.einsum("jab,bc->jac", qp.Gamma, V)
    inputs = np.einsum("jab,bc->jac", qp.Psi, theta) + np.einsum("jab,bc->jac", qp.Theta, V)
    return NodeLaw(theta, V, states, inputs, qp, law, relaxed)


def validity_rows(nl: NodeLaw, magnitudes: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Rows ``c`` with ``c . z <= 0`` on the region where the node's law is its optimiser.

    With ``magnitudes`` also the size of the terms each row was computed from,
    so that a row equal to zero up to round-off can be recognised as such (a
    weakly active constraint whose slack vanishes on the whole region).
    """
    qp, law = nl.qp, nl.law
    I = law.inactive
    e = np.zeros(nl.theta.shape[1])
    e[-1] = 1.0
    primal = qp.A[I] @ nl.v - qp.s[I] @ nl.theta - np.outer(qp.b[I], e)
    dual = -(law.Lm @ nl.theta + np.outer(law.lm, e))
    rows = np.vstack([primal, dual])
    if not magnitudes:
        return rows
    T, V = np.abs(nl.theta), np.abs(nl.v)
    size_p = np.abs(qp.A[I]) @ V + np.abs(qp.s[I]) @ T + np.outer(np.abs(qp.b[I]), e)
    size_d = np.abs(law.Lm) @ T + np.outer(np.abs(law.lm), e)
    return rows, np.max(np.vstack([size_p, size_d]), axis=1)


class Form:
    """A quadratic form ``z' P z`` in ``z = (x, 1)`` (what ratios compute on a cell).

    ``scale`` bounds the magnitude of the terms it was computed from
    (elementwise), so that a difference of two equal values is recognised as
    zero within round-off.
    """

    __slots__ = ("P", "scale")

    def __init__(self, P: np.ndarray, scale: np.ndarray | None = None) -> None:
        self.P = P
        self.scale = np.abs(P) if scale is None else scale

    def __add__(self, other: Form) -> Form:
        return Form(self.P + other.P, self.scale + other.scale)

    def __sub__(self, other: Form) -> Form:
        return Form(self.P - other.P, self.scale + other.scale)

    def __neg__(self) -> Form:
        return Form(-self.P, self.scale)

    def __mul__(self, scalar: float) -> Form:
        return Form(float(scalar) * self.P, abs(float(scalar)) * self.scale)

    __rmul__ = __mul__


@dataclass
class CellEvaluation:
    """The ratios' evaluation protocol on one leaf: values and stage costs as :class:`Form`."""

    N: int
    Ntilde: int
    laws: dict[str, NodeLaw]

    def value(self, node: str) -> Form:
        return Form(self.laws[node].value_form())

    def stage_cost(self, node: str, n: int) -> Form:
        return Form(self.laws[node].stage_form(n))


# ----------------------------------------------------------------------------- geometry
def chebyshev(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball in ``H x <= h`` (radius < 0: empty).

    cddlib's simplex (an order of magnitude less overhead than scipy's HiGHS
    wrapper on these small LPs), with HiGHS as the fallback.
    """
    import cdd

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
    hull = ConvexHull(coords)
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
        leaf are those over the facets that do not contain the origin.
        """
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
    root = _hom(np.eye(nx), np.zeros(nx))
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
    nx = H0.shape[1]
    rng = np.random.default_rng(seed)
    norms = np.linalg.norm(H0, axis=1)
    stack = [(H0 / norms[:, None], h0 / norms)]
    leaves: list[Leaf] = []
    pieces = slivers = 0
    _, radius0 = chebyshev(*stack[0])
    if radius0 <= 0:
        raise PartitionError("the domain X1 has an empty interior")
    from hcmpc.sets._polyhedra import vertices as cdd_vertices

    extent = float(np.max(np.linalg.norm(cdd_vertices(*stack[0]), axis=1)))  # X1 in this ball
    scale = 1.0 + extent
    # pieces and cells thinner than this are covered by continuity: each of their points is
    # within it of a neighbouring leaf (nearly coincident region boundaries, or a lower-
    # dimensional cell widened by the feasibility tolerance)
    thin = max(1e-8 * radius0, 4.0 * FEASIBILITY_TOL * scale)
    while stack:
        if pieces >= max_pieces or time.perf_counter() - start > time_limit:
            raise PartitionError(f"partition budget exhausted after {pieces} pieces "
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
    return Partition(leaves, tuple(name for name, *_ in chain), pieces,
                     time.perf_counter() - start, slivers)


def _make_leaf(H: np.ndarray, h: np.ndarray, inner: np.ndarray, laws: dict[str, NodeLaw],
               n_piece_rows: int, scale: float) -> tuple[Leaf, tuple[np.ndarray, np.ndarray]]:
    """The leaf ``H x <= h`` (vertices, irredundant rows) and its cell facets to split along.

    ``scale`` (``1 +`` the radius of a ball around 0 containing the domain) makes
    the vertex tolerances relative.
    """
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
        irredundant = _facet_rows(H, h, vertices, scale)
    Hk, hk = H[irredundant], h[irredundant]
    _check_vertices(laws, vertices)
    contains_origin = bool(np.all(hk >= -1e-12 * scale))
    cell_rows = [i for i in irredundant if i >= n_piece_rows]
    return Leaf(Hk, hk, vertices, laws, contains_origin, scale), (H[cell_rows], h[cell_rows])


def _facet_rows(H: np.ndarray, h: np.ndarray, V: np.ndarray, scale: float) -> list[int]:
    """Rows of ``H x <= h`` that are facets of the polytope with vertices ``V`` (one per facet)."""
    nx = H.shape[1]
    if V.shape[0] <= nx or np.linalg.matrix_rank(V - V[0], tol=1e-12 * scale) < nx:
        raise PartitionError("a leaf has no interior (degenerate partition)")
    tight = np.abs(V @ H.T - h) <= 1e-9 * scale  # (vertices, rows)
    facets: list[int] = []
    for i in np.nonzero(tight.sum(axis=0) >= nx)[0]:
        on = V[tight[:, i]]
        if np.linalg.matrix_rank(on - on[0], tol=1e-12 * scale) < nx - 1:
            continue
        if not any(np.allclose(H[i], H[j], atol=1e-12) and abs(h[i] - h[j]) <= 1e-12 * scale
                   for j in facets):
            facets.append(int(i))
    return facets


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
