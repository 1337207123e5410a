"""Proven bounds of a ratio of quadratics over simplices (branch and bound with Bernstein bounds).

On a simplex with vertices ``v_0 .. v_d`` a point is ``x = sum_i b_i v_i`` with
barycentric ``b`` on the unit simplex, so a quadratic form ``q(x) = z'Pz``,
``z = (x, 1)``, is the homogeneous quadratic ``sum_ij b_i b_j z_i'P z_j``. Its
Bernstein coefficients ``B_ij = z_i' P z_j`` bound it:
``min B <= q <= max B`` on the simplex, with an overestimate that shrinks
quadratically with the simplex's diameter.

For ``sup q1/q2`` with ``q2 >= 0`` (a denominator cost), ``sup <= t`` holds on a
simplex as soon as every Bernstein coefficient of ``q1 - t q2`` is ``<= 0``.
:func:`bound_sup` keeps the best attained ratio ``W`` (a *witness*: vertices
and bisection midpoints are evaluated), sets ``t = W + tol`` and bisects the
simplices (longest edge) until every one of them is proven, so the returned
``value = t`` is a proven upper bound within ``tol`` of an attained value.
Raising ``t`` keeps earlier proofs valid because ``q2 >= 0``.

Round-off counts against the claim. The coefficients are computed in floating
point from forms that carry their own round-off; a simplex is proven at ``t``
only when every computed coefficient plus a bound of its error is ``<= 0``
(:func:`margin`): ``gamma_{2d+2} = (2d+2) u / (1 - (2d+2) u)`` of the
magnitudes for the two products and the subtraction (Higham, *Accuracy and
Stability of Numerical Algorithms*, sec. 3.5), plus :data:`FORM_ROUNDOFF` of the
magnitudes of the terms the forms were computed from (``S1``, ``S2``: the forms'
own round-off). The true ``q1 - t q2`` of those forms is then ``<= 0`` on the
simplex. In ratio units the error allowed is ``margin / q2``, so a cell whose
denominator is tiny next to the magnitudes of its forms is refined and, if the
margin does not fall below ``tol q2``, left unproven: never accepted with an
error larger than the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: round-off of a form relative to the magnitudes of the terms it was computed from (its
#: ``scale``; the laws come from one KKT solve per node, composed along the nodes)
FORM_ROUNDOFF = 1e-12
#: round-off of a ratio re-evaluated by the QP solvers against the laws', relative to ``1 + |r|``
WITNESS_ROUNDOFF = 1e-11
#: try the tangent-plane bound on concave simplices before bisecting them (off: Bernstein
#: bounds and bisection only, as before issue 31; benchmarks compare the two)
CURVATURE = True
#: unit round-off of float64
_U = float(np.finfo(float).eps) / 2.0


def margin(d: int) -> float:
    """Relative error bound of a coefficient of ``q1 - t q2`` over the magnitudes ``M1 + |t| M2``.

    ``gamma_{2d+2}`` for ``Z P Z'`` (two products of length ``d``), ``t B2`` and the
    difference, plus :data:`FORM_ROUNDOFF`; the magnitudes ``M = |Z| S |Z|'`` are sums of
    nonnegative terms, computed within ``gamma_{2d}`` relative, so the sum is enlarged by
    that factor (and a little more for the sum itself).
    """
    k = 2 * d + 2
    gamma = k * _U / (1.0 - k * _U)
    return (gamma + FORM_ROUNDOFF) * (1.0 + 2.0 * gamma)


@dataclass(frozen=True)
class SideBound:
    """A proven (or best available) bound of one side of a ratio over a set.

    Attributes
    ----------
    value : float
        The safe side: an upper bound of the sup (``inf``: ``+inf`` when none).
    witness_value : float
        The largest ratio attained at an evaluated point.
    witness_state : ndarray or None
        Where it is attained.
    proven : bool
        ``value - witness_value <= tol``: the bound was closed within the tolerance.
    simplices : int
        Simplices examined.
    """

    value: float
    witness_value: float
    witness_state: np.ndarray | None
    proven: bool
    simplices: int


def _pointwise(Zv: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``z' P z`` at points ``Zv`` (M, d) with forms (M, d, d)."""
    return np.sum(np.matmul(P, Zv[:, :, None])[:, :, 0] * Zv, axis=1)


def _ratios(Zv: np.ndarray, P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Ratios at points ``Zv`` (M, d) with forms (M, d, d); NaN where the denominator is not > 0."""
    num = _pointwise(Zv, P1)
    den = _pointwise(Zv, P2)
    scale = _pointwise(np.abs(Zv), np.abs(P2))
    ok = den > 1e-12 * np.maximum(scale, 1e-300)
    out = np.full(num.shape, np.nan)
    out[ok] = num[ok] / den[ok]
    return out


def _quad(Z: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``Z_s P_s Z_s'`` for every simplex ``s`` (batched matrix products)."""
    return np.matmul(np.matmul(Z, P), np.swapaxes(Z, 1, 2))


@dataclass
class _Simplices:
    """Simplices, the cell of each, and their Bernstein coefficients (once per simplex).

    The forms are per cell (``F1``, ``F2`` and their magnitudes ``G1``, ``G2``, shared
    by the cell's simplices, never copied per simplex); a simplex reads its cell's
    through ``cell``. Bisection and pruning move only the simplices' vertices, cell
    indices and coefficients.
    """

    Z: np.ndarray
    cell: np.ndarray
    F1: np.ndarray
    F2: np.ndarray
    G1: np.ndarray
    G2: np.ndarray

    def __post_init__(self) -> None:
        A = np.abs(self.Z)
        c = self.cell
        self.B1, self.B2 = _quad(self.Z, self.F1[c]), _quad(self.Z, self.F2[c])
        self.M1, self.M2 = _quad(A, self.G1[c]), _quad(A, self.G2[c])

    def forms(self, which: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
        """The numerator and denominator forms of the simplices ``which``."""
        c = self.cell[which]
        return self.F1[c], self.F2[c]

    def open(self, t: float) -> np.ndarray:
        """Where ``q1 - t q2 <= 0`` is not proven by the Bernstein coefficients.

        Every coefficient must stay ``<= 0`` with its error bound added
        (:func:`margin` of the magnitudes ``M1 + |t| M2``, from ``S1``, ``S2``:
        elementwise bounds of the terms the forms were computed from).
        """
        rel = margin(self.Z.shape[2])
        slack = self.B1 - t * self.B2 + rel * (self.M1 + abs(t) * self.M2)
        return np.max(slack, axis=(1, 2)) > 0.0

    def concave_cells(self, t: float) -> np.ndarray:
        """Where ``q1 - t q2`` is concave on the simplex, up to round-off (a filter only:
        the tangent-plane bound is proven on any simplex).

        On a full-dimensional simplex its curvature is that of the form's ``x`` block on
        all of ``R^nx``: one eigenvalue problem per cell, not per simplex; a lower-dimensional
        simplex (a facet of a cell around the origin) is tested on its own tangent space.
        """
        from hcmpc.certificates.bounds.curvature import concave_mask

        _, k1, d = self.Z.shape
        if k1 < d:
            return concave_mask(self.B1 - t * self.B2)
        cells, back = np.unique(self.cell, return_inverse=True)
        A = self.F1[cells, :-1, :-1] - t * self.F2[cells, :-1, :-1]
        A = 0.5 * (A + np.swapaxes(A, 1, 2))
        top = np.linalg.eigvalsh(A)[:, -1]
        return (top <= 1e-9 * np.max(np.abs(A), axis=(1, 2)))[back.reshape(-1)]

    def concave(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the tangent-plane bound proves ``q1 - t q2 <= 0``; the simplices tried and
        the points it used there.

        Only the simplices where ``q1 - t q2`` is concave (up to round-off) on the
        simplex are tried (:func:`~hcmpc.certificates.bounds.curvature.tangent_bound`);
        the points are the homogeneous maximisers, candidates for the witness.
        """
        from hcmpc.certificates.bounds.curvature import tangent_bound

        proven = np.zeros(len(self), dtype=bool)
        idx = np.nonzero(self.concave_cells(t))[0]
        if idx.size == 0:
            return proven, idx, np.zeros((0, self.Z.shape[2]))
        C = self.B1[idx] - t * self.B2[idx]
        E = margin(self.Z.shape[2]) * (self.M1[idx] + abs(t) * self.M2[idx])
        bound, b = tangent_bound(C, E)
        proven[idx] = bound <= 0.0
        return proven, idx, np.einsum("si,sid->sd", b, self.Z[idx])

    def keep(self, mask: np.ndarray) -> _Simplices:
        out = object.__new__(_Simplices)
        for name in ("F1", "F2", "G1", "G2"):
            setattr(out, name, getattr(self, name))
        for name in ("Z", "cell", "B1", "B2", "M1", "M2"):
            setattr(out, name, getattr(self, name)[mask])
        return out

    def __len__(self) -> int:
        return int(self.Z.shape[0])


def bound_sup(Z: np.ndarray, P1: np.ndarray, P2: np.ndarray, tol: float,
              max_simplices: int, S1: np.ndarray | None = None,
              S2: np.ndarray | None = None,
              seed: tuple[float, np.ndarray] | None = None,
              cells: np.ndarray | None = None) -> SideBound:
    """Proven upper bound of ``sup z'P1z / z'P2z`` over the union of simplices.

    Parameters
    ----------
    Z : ndarray, shape (S, k+1, d)
        Homogeneous vertices ``(x, 1)`` of ``S`` simplices of dimension ``k``.
    P1, P2 : ndarray, shape (S, d, d) or (C, d, d) with ``cells``
        Numerator and denominator forms on each simplex (``z'P2z >= 0`` there).
    tol : float
        Absolute gap between the proven bound and an attained value.
    max_simplices : int
        Budget; when exceeded the bound of the simplices still open is used,
        ``proven`` is False and ``value`` may be ``inf``.
    S1, S2 : ndarray, optional
        Elementwise magnitudes of the terms ``P1``, ``P2`` were computed from
        (default ``|P1|``, ``|P2|``); a difference of two equal values then
        counts as zero within round-off.
    seed : (value, state), optional
        A ratio attained at ``state`` elsewhere (another part of a union,
        :mod:`~hcmpc.certificates.bounds.balance`): when it exceeds the ratios at the
        vertices it is the witness the simplices are proven against (and the one
        returned), so a part of a union is proven within the tolerance of the
        union's best witness, not of its own.
    cells : ndarray of int, shape (S,), optional
        The cell of each simplex: ``P1``, ``P2``, ``S1``, ``S2`` are then per cell (the
        forms a cell's simplices share; default: one per simplex).

    Notes
    -----
    Simplices proven at ``t = W`` (the attained maximum itself, with the round-off
    margin) need no tolerance; if all are, the bound is ``W``.
    """
    S, k1, d = Z.shape
    if S == 0:
        return SideBound(-np.inf, -np.inf, None, True, 0)
    cells = np.arange(S) if cells is None else np.asarray(cells, dtype=np.intp)
    flat = Z.reshape(-1, d)
    r = _ratios(flat, np.repeat(P1[cells], k1, axis=0), np.repeat(P2[cells], k1, axis=0))
    witness, where = -np.inf, None
    if np.any(np.isfinite(r)):
        i = int(np.nanargmax(r))
        witness, where = float(r[i]), flat[i, :-1].copy()
    if seed is not None and np.isfinite(seed[0]) and seed[0] > witness:
        witness, where = float(seed[0]), np.array(seed[1], dtype=float)
    work = _Simplices(Z, cells, P1, P2, np.abs(P1) if S1 is None else S1,
                      np.abs(P2) if S2 is None else S2)
    examined = S
    level = -np.inf  # the largest t (+ its round-off in ratio units) a simplex was proven at
    if np.isfinite(witness):
        n = len(work)
        work = work.keep(work.open(witness))
        level = witness if len(work) < n else level
        work, level = _within(work, witness, _target(witness, tol), level)
        if len(work) == 0:
            return SideBound(max(witness, level), witness, where, True, examined)
    while True:
        t = _target(witness, tol) if np.isfinite(witness) else 0.0
        if np.isfinite(witness):
            work, level = _within(work, witness, t, level)
        n = len(work)
        work = work.keep(work.open(t))
        if len(work) and CURVATURE:
            closed, tried, points = work.concave(t)  # a small QP per concave simplex
            witness, where = _better(points, *work.forms(tried), witness, where)
            work = work.keep(~closed)
        level = max(level, t) if len(work) < n else level
        if len(work) == 0:
            return SideBound(float(max(level, witness)), witness, where, np.isfinite(witness),
                             examined)
        examined += len(work)
        if examined > max_simplices:
            return SideBound(max(t, level, _fallback(work)), witness, where, False, examined)
        work, mid = _bisect(work)
        witness, where = _better(mid, *work.forms(slice(0, len(mid))), witness, where)


def _target(witness: float, tol: float) -> float:
    """The level ``t`` a bound is proven at: a hair below ``W + tol``, so that the gap stays
    ``<= tol`` in floating point and after the witness is re-evaluated by the QP solvers
    (:func:`~hcmpc.certificates.evidence.global_._check_witnesses`, whose ratio differs from
    the laws' by round-off, :data:`WITNESS_ROUNDOFF` relative)."""
    headroom = max(1e-6 * tol, min(1e-2 * tol, WITNESS_ROUNDOFF * (1.0 + abs(witness))))
    return witness + tol - headroom


def _better(Zv: np.ndarray, P1: np.ndarray, P2: np.ndarray, witness: float,
            where: np.ndarray | None) -> tuple[float, np.ndarray | None]:
    """The witness, replaced by the best ratio at the points ``Zv`` where that is larger."""
    r = _ratios(Zv, P1, P2)
    if np.any(np.isfinite(r)):
        i = int(np.nanargmax(r))
        if r[i] > witness:
            return float(r[i]), Zv[i, :-1].copy()
    return witness, where


def _bisect(work: _Simplices) -> tuple[_Simplices, np.ndarray]:
    """Every simplex cut in two along its longest edge (left halves first), and the midpoints."""
    Z = work.Z
    k1 = Z.shape[1]
    X = Z[:, :, :-1]
    diff = X[:, :, None, :] - X[:, None, :, :]
    lengths = np.sum(diff * diff, axis=-1)
    flat_idx = np.argmax(lengths.reshape(Z.shape[0], -1), axis=1)
    a, b = np.divmod(flat_idx, k1)
    rows = np.arange(Z.shape[0])
    mid = 0.5 * (Z[rows, a] + Z[rows, b])
    left, right = Z.copy(), Z.copy()
    left[rows, a] = mid
    right[rows, b] = mid
    return _Simplices(np.concatenate([left, right]), np.concatenate([work.cell, work.cell]),
                      work.F1, work.F2, work.G1, work.G2), mid


def _within(work: _Simplices, t: float, target: float,
            level: float) -> tuple[_Simplices, float]:
    """Close the simplices whose sup is proven ``<= t + epsilon <= target``; the rest, and the
    largest ``t + epsilon`` used.

    ``q1 - t q2 <= max C + max E`` on a simplex (``C`` the coefficients, ``E`` their error
    bounds) and ``q2 >= min(B2 - E2) > 0``, so ``q1/q2 <= t + epsilon`` with ``epsilon =
    (max C + max E) / min(B2 - E2)``: the round-off counted against the claim relative to
    the denominator. A ratio identically equal to ``t`` (coefficients zero within round-off)
    is proven at ``t`` plus its round-off in ratio units, not at ``t + tol``.
    """
    if len(work) == 0:
        return work, level
    rel = margin(work.Z.shape[2])
    err = rel * np.max(work.M1 + abs(t) * work.M2, axis=(1, 2))
    top = np.max(work.B1 - t * work.B2, axis=(1, 2)) + err
    low = np.min(work.B2 - rel * work.M2, axis=(1, 2))
    # where the numerator is t q2 within round-off, the denominator's tangent-plane lower
    # bound (tight where it is convex) when its Bernstein one is not positive
    unsure = np.nonzero(~(low > 0.0) & (top <= 2.0 * err))[0]
    if CURVATURE and unsure.size:
        from hcmpc.certificates.bounds.curvature import tangent_bound

        up, _ = tangent_bound(-work.B2[unsure], rel * work.M2[unsure])
        low[unsure] = np.maximum(low[unsure], -up)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.where(low > 0.0, np.maximum(top, 0.0) / low, np.inf)
    ok = t + eps <= target
    if np.any(ok):
        level = max(level, float(np.max(t + eps[ok])))
    return work.keep(~ok), level


def _fallback(work: _Simplices) -> float:
    """A proven bound of the ratio over the simplices still open (``inf`` when none is found).

    The candidate is the largest coefficient ratio ``(B1 + E1) / (B2 - E2)`` over the
    coefficients whose denominator stays positive with its error bound ``E2`` (``q1/q2``
    is their mediant), raised by a hair; it is returned only if the simplices are proven
    at it like at any ``t`` (every coefficient of ``q1 - t q2`` with its margin ``<= 0``).
    """
    rel = margin(work.Z.shape[2])
    low = work.B2 - rel * work.M2
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(low > 0.0, (work.B1 + rel * work.M1) / low, -np.inf)
    t = float(np.max(ratio))
    if not np.isfinite(t):
        return float(np.inf)
    t += 1e-9 * abs(t) + 1e-300
    return t if not np.any(work.open(t)) else float(np.inf)


def bound_inf(Z: np.ndarray, P1: np.ndarray, P2: np.ndarray, tol: float,
              max_simplices: int, S1: np.ndarray | None = None,
              S2: np.ndarray | None = None,
              seed: tuple[float, np.ndarray] | None = None,
              cells: np.ndarray | None = None) -> SideBound:
    """Proven lower bound of ``inf z'P1z / z'P2z`` (as :func:`bound_sup` of the negated ratio).

    The returned ``value`` is the lower bound and ``witness_value`` the smallest
    attained ratio (``seed``: one attained elsewhere, as :func:`bound_sup`).
    """
    up = bound_sup(Z, -P1, P2, tol, max_simplices, S1, S2,
                   None if seed is None else (-seed[0], seed[1]), cells)
    return SideBound(-up.value, -up.witness_value, up.witness_state, up.proven, up.simplices)
