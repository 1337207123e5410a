"""The steps of :func:`hcmpc.sets.invariant.control_invariant_set`.

``Problem.step(within, target)`` is the one-step set
``within ∩ Pre(target)``; the outer recursion calls it with
``within = Omega_k`` and ``target = Problem.target(Omega_k)``, the inner one with
``within = Omega_k`` and a growing control invariant ``target``.

Robust sets
-----------
With a bounded additive disturbance ``x+ = A x + B u + w``, ``w in W`` (a
polytope), the robust pre-set is ``Pre_W(Omega) = Pre(Omega ⊖ W)``, and the
Pontryagin difference of ``Omega = {x : H x <= h}`` is exactly
``{x : H x <= h - sigma_W(H)}`` with the support function
``sigma_W(H_i) = max_{w in W} H_i w`` (the maximum over the vertices of ``W``).
:meth:`Problem.target` returns it; the vertex check and the contraction test
read the same shrunk rows, so every step of the module holds for the robust
recursion ``Omega_{k+1} = Omega_k ∩ Pre_W(Omega_k)`` unchanged. The inner
recursion grows from an equilibrium, which is not robustly invariant: it is not
used for robust sets.

Extrapolation and its proof
---------------------------
When three consecutive outer iterates have the same facet normals and every
offset converges geometrically (``h_{k+1} - h_{k+2} = q (h_k - h_{k+1})``,
``q < 1``), Aitken's formula gives the limit offsets ``h*`` of
``P* = {x : H x <= h*}``. ``P*`` is accepted only if it passes the vertex
check (control invariance), and it is *proven* maximal by a contraction test:
with ``d = h_{k+2} - h* >= 0`` and the family ``P(s) = {x : H x <= h* + s d}``
(``P(1)`` is the last iterate ``Omega``), if for some ``rho > 1``

.. math:: \\Omega \\cap \\mathrm{Pre}(P(s)) \\subseteq P(s / \\rho)
          \\quad \\text{for all } s \\in [0, 1],

then by induction every later iterate lies in ``P(rho^{-j})``, so the maximal
set (the intersection of all iterates) lies in ``P(0) = P*``. The condition
is linear in ``(x, u, s)``: one LP per facet
``max H_i x - (d_i / rho) s`` over ``x in Omega, u in U,
H (A x + B u) <= h* + s d, 0 <= s <= 1``, which must not exceed ``h*_i``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.sets import _polyhedra as poly

Rows = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True, eq=False)
class Candidate:
    """A verified control invariant set: rows, vertices, how it was found, worst vertex margin."""

    rows: Rows
    vertices: np.ndarray
    method: str
    margin: float


@dataclass(frozen=True, eq=False)
class Limit:
    """An extrapolated, verified limit; ``proven``: the contraction test shows it is maximal."""

    candidate: Candidate
    proven: bool


def crossing(rows: Rows, points: np.ndarray) -> float:
    """``max_i max_p (H_i p - h_i)``: how far ``points`` cross the rows (``-inf`` if no points)."""
    H, h = rows
    if points.shape[0] == 0 or H.shape[0] == 0:
        return -np.inf
    return float(np.max(H @ points.T - h[:, None]))


def _match(H_ref: np.ndarray, H: np.ndarray, tol: float = 1e-7) -> np.ndarray | None:
    """Permutation ``perm`` with ``H[perm] ≈ H_ref`` (same facet normals), or None."""
    if H_ref.shape != H.shape:
        return None
    dist = np.max(np.abs(H_ref[:, None, :] - H[None, :, :]), axis=2)
    perm = np.argmin(dist, axis=1)
    if np.max(dist[np.arange(H.shape[0]), perm]) > tol or np.unique(perm).size != perm.size:
        return None
    return perm


class Problem:
    """``x+ = A x + B u (+ w)``, ``U = {u : Hu u <= hu}`` (normalised rows), the absolute
    tolerance and, for robust sets, the vertices of the disturbance set ``W``."""

    def __init__(self, A: np.ndarray, B: np.ndarray, Hu: np.ndarray, hu: np.ndarray,
                 tol: float, W_vertices: np.ndarray | None = None) -> None:
        self.A, self.B, self.Hu, self.hu, self.tol = A, B, Hu, hu, float(tol)
        self.nx, self.nu = B.shape
        self.u_bounded = poly.is_bounded(Hu, hu)
        self.W_vertices = W_vertices

    @property
    def robust(self) -> bool:
        """Whether the sets are robust to a disturbance ``w in W``."""
        return self.W_vertices is not None

    def target(self, rows: Rows) -> Rows:
        """The set the successor ``A x + B u`` must reach: ``rows ⊖ W`` (``rows`` if nominal)."""
        if self.W_vertices is None:
            return rows
        H, h = rows
        return H, h - np.max(H @ self.W_vertices.T, axis=1)

    # -- one step -------------------------------------------------------------
    def lifted(self, within: Rows, target: Rows) -> Rows:
        """Rows of ``{(x, u) : x in within, u in U, A x + B u in target}``."""
        (Hw, hw), (Ht, ht) = within, target
        zeros_u = np.zeros((Hw.shape[0], self.nu))
        zeros_x = np.zeros((self.Hu.shape[0], self.nx))
        H = np.vstack([np.hstack([Hw, zeros_u]), np.hstack([zeros_x, self.Hu]),
                       np.hstack([Ht @ self.A, Ht @ self.B])])
        return H, np.concatenate([hw, self.hu, ht])

    def step(self, within: Rows, target: Rows) -> Rows | None:
        """``within ∩ Pre(target)`` as irredundant normalised rows; None when it is empty."""
        lifted = self.lifted(within, target)
        if self.u_bounded:
            gen = poly.Generators(poly.vertices(*lifted), np.zeros((0, self.nx + self.nu)))
        else:
            gen = poly.generators(*lifted)
        if gen.points.shape[0] == 0:
            return None
        points = poly.dedupe_points(gen.points[:, : self.nx], tol=self.tol * 1e-3)
        rays = gen.rays[:, : self.nx]
        norms = np.linalg.norm(rays, axis=1)
        rays = rays[norms > 1e-12] / norms[norms > 1e-12, None]
        H, h = poly.hull(points, rays)
        if crossing((H, h), points) > self.tol:
            raise poly.NumericalRangeError(
                "the convex hull of the projected vertices does not contain them (a numerical "
                "breakdown); loosen tol or lower max_facets"
            )
        return poly.remove_redundant(H, h, self.tol * 1e-2)

    def verify(self, rows: Rows, V: np.ndarray) -> tuple[bool, float]:
        """The vertex check: every vertex has an input in U keeping ``A v + B u`` in ``rows``."""
        if V.shape[0] == 0:
            return False, float("nan")
        margins, _ = poly.step_margins(self.A, self.B, V, self.target(rows), (self.Hu, self.hu))
        worst = float(np.max(margins))
        return bool(np.all(np.isfinite(margins)) and worst <= self.tol), worst

    def candidate(self, rows: Rows, method: str) -> Candidate | None:
        """``rows`` as a verified :class:`Candidate`, or None when empty or not invariant."""
        V = poly.vertices(*rows)
        ok, margin = self.verify(rows, V)
        return Candidate(rows, V, method, margin) if ok else None

    # -- extrapolated limit -----------------------------------------------------
    def extrapolate(self, last: list[Rows]) -> Limit | None:
        """Aitken limit of the last three outer iterates, verified; None when not applicable."""
        if len(last) < 3:
            return None
        H, h2 = last[-1]
        offsets = []
        for rows in last[:-1]:
            perm = _match(H, rows[0])
            if perm is None:
                return None
            offsets.append(rows[1][perm])
        h0, h1 = offsets
        d1, d2 = h0 - h1, h1 - h2
        if np.any(d1 < -self.tol) or np.any(d2 < -self.tol):
            return None
        moving = d1 > self.tol
        if not np.any(moving) or np.any(d2[~moving] > self.tol):
            return None
        q = np.zeros_like(d1)
        q[moving] = d2[moving] / d1[moving]
        if np.any(q > 1.0 - 1e-3):
            return None
        h_star = h2.copy()
        h_star[moving] -= d2[moving] * q[moving] / (1.0 - q[moving])
        if poly.chebyshev(H, h_star) is None:
            return None
        # rows of the iterates may become redundant in the limit (a slab that closes)
        cand = self.candidate(poly.remove_redundant(H, h_star, self.tol * 1e-2),
                              "extrapolated limit")
        if cand is None:
            return None
        rho = 2.0 / (1.0 + float(np.max(q)))
        return Limit(cand, self._contracts((H, h2), (H, h_star), rho))

    def _contracts(self, omega: Rows, limit: Rows, rho: float) -> bool:
        """The contraction test of the module docstring (one LP per facet)."""
        (Hw, hw), (H, h_star) = omega, limit
        d = np.maximum(hw - h_star, 0.0)
        nx, nu = self.nx, self.nu
        lift_H, lift_h = self.lifted(omega, self.target(limit))
        s_col = np.concatenate([np.zeros(Hw.shape[0] + self.Hu.shape[0]), -d])[:, None]
        A_ub = np.vstack([np.hstack([lift_H, s_col]),
                          np.eye(1, nx + nu + 1, nx + nu), -np.eye(1, nx + nu + 1, nx + nu)])
        b_ub = np.concatenate([lift_h, [1.0, 0.0]])
        blocks = [(np.concatenate([H[i], np.zeros(nu), [-d[i] / rho]]), A_ub, b_ub)
                  for i in range(H.shape[0])]
        for i, (status, value, _) in enumerate(poly.lp_max_blocks(blocks)):
            if status != 0 or value > h_star[i] + self.tol:
                return False
        return True

    # -- inner recursion --------------------------------------------------------
    def equilibrium(self, within: Rows) -> np.ndarray | None:
        """An equilibrium ``x = A x + B u``, ``x in within``, ``u in U``, deepest inside both."""
        (Hw, hw), nx, nu = within, self.nx, self.nu
        c = np.zeros(nx + nu + 1)
        c[-1] = 1.0
        A_ub = np.vstack([np.hstack([Hw, np.zeros((Hw.shape[0], nu)), np.ones((Hw.shape[0], 1))]),
                          np.hstack([np.zeros((self.Hu.shape[0], nx)), self.Hu,
                                     np.ones((self.Hu.shape[0], 1))]),
                          np.eye(1, nx + nu + 1, nx + nu)])
        b_ub = np.concatenate([hw, self.hu, [1e6]])
        A_eq = np.hstack([self.A - np.eye(nx), self.B, np.zeros((nx, 1))])
        status, value, z = poly.lp_max(c, A_ub, b_ub, A_eq, np.zeros(nx))
        if status != 0 or z is None or value < -self.tol:
            return None
        return z[:nx]

    def inner_recursion(self, omega: Rows, iterations: int, max_facets: int) -> Candidate | None:
        """``K_0 = {x_e}``, ``K_{i+1} = Omega ∩ Pre(K_i)``: control invariant sets growing in Omega.

        ``{x_e}`` is invariant (``u_e`` holds it), and ``K_i ⊆ K_{i+1} ⊆ Pre(K_i)``
        by induction, so every ``K_i`` is control invariant; the last one within
        the facet budget that passes the vertex check is returned. Not for robust sets
        (``{x_e}`` is not robustly invariant): ``None``.
        """
        if self.robust:
            return None
        x_e = self.equilibrium(omega)
        if x_e is None:
            return None
        eye = np.eye(self.nx)
        K: Rows = (np.vstack([eye, -eye]), np.concatenate([x_e, -x_e]))
        grown: list[Rows] = []
        outer_V = poly.vertices(*omega)
        for _ in range(iterations):
            nxt = self.step(omega, K)
            if nxt is None or nxt[0].shape[0] > max_facets:
                break
            stationary = crossing(K, poly.vertices(*nxt)) <= self.tol
            K = nxt
            grown.append(K)
            if stationary or crossing(K, outer_V) <= self.tol:
                break
        for rows in reversed(grown):
            cand = self.candidate(rows, "inner recursion")
            if cand is not None:
                return cand
        return None
