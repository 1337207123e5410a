"""Up-front checks of the paper's standing assumptions.

:func:`check_control_invariance` tests Assumption 2 (``X1`` is control
invariant for ``U``): for every ``x`` in ``X1`` some ``u`` in ``U`` keeps
``f(x, u)`` in ``X1``. For linear dynamics and a polyhedral ``X1`` the set

.. math:: \\mathrm{Pre}(X_1) = \\{x : \\exists u \\in U,\\ A x + B u \\in X_1\\}

is convex (a projection of a polyhedron), so ``X1 ⊆ Pre(X1)`` holds exactly
when every vertex of ``X1`` lies in ``Pre(X1)``: one LP per vertex. In one
dimension the vertices are the two ends of the interval. Other cases
(nonlinear dynamics or sets, CBF constraints, unbounded ``X1``) are not
decided and return ``invariant=None`` with the reason.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linprog

from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.sets import Box, Constraint, Intersection, Polytope

#: largest number of row combinations tried by the vertex enumeration
MAX_COMBINATIONS = 20000


@dataclass(frozen=True)
class InvarianceCheck:
    """Result of :func:`check_control_invariance`.

    Attributes
    ----------
    invariant : bool or None
        True: ``X1`` is control invariant; False: it is not (``witness`` is a
        state of ``X1`` from which no input keeps the next state in ``X1``);
        None: the check does not apply (``reason`` says why).
    reason : str
    method : str
        ``"interval-endpoints"``, ``"polytope-vertices"`` or ``"not-applicable"``.
    witness : ndarray or None
        The failing vertex.
    margin : float or None
        At the witness, how far the best admissible input leaves ``f(x, u)``
        outside ``X1`` (the largest row violation).
    vertices : int
        Number of vertices checked.
    """

    invariant: bool | None
    reason: str
    method: str
    witness: np.ndarray | None = None
    margin: float | None = None
    vertices: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "invariant": self.invariant,
            "reason": self.reason,
            "method": self.method,
            "witness": None if self.witness is None else self.witness.tolist(),
            "margin": self.margin,
            "vertices": self.vertices,
        }


def _rows(constraint: Constraint) -> tuple[np.ndarray, np.ndarray] | None:
    """``(H, h)`` of a static polyhedral constraint, else None."""
    if isinstance(constraint, (Box, Polytope)):
        rows = constraint.affine_rows()
        return rows.E, rows.e
    if isinstance(constraint, Intersection):
        parts = [_rows(p) for p in constraint.parts]
        if any(p is None for p in parts):
            return None
        return (np.vstack([p[0] for p in parts]),  # type: ignore[index]
                np.concatenate([p[1] for p in parts]))  # type: ignore[index]
    return None


def _not_applicable(reason: str) -> InvarianceCheck:
    return InvarianceCheck(None, reason, "not-applicable")


def _vertices(H: np.ndarray, h: np.ndarray, tol: float) -> np.ndarray | None:
    """Vertices of the bounded polytope ``H x <= h`` (None if too many rows to enumerate)."""
    m, n = H.shape
    if n == 1:
        up = [h[i] / H[i, 0] for i in range(m) if H[i, 0] > 0]
        lo = [h[i] / H[i, 0] for i in range(m) if H[i, 0] < 0]
        return np.array([[max(lo)], [min(up)]])
    if math.comb(m, n) > MAX_COMBINATIONS:
        return None
    found: list[np.ndarray] = []
    scale = 1.0 + float(np.max(np.abs(h)))
    for rows in itertools.combinations(range(m), n):
        sub = H[list(rows)]
        if abs(np.linalg.det(sub)) < 1e-12:
            continue
        v = np.linalg.solve(sub, h[list(rows)])
        if np.all(H @ v <= h + tol * scale) and not any(np.allclose(v, w, atol=1e-9) for w in found):
            found.append(v)
    return np.array(found)


def _bounded(H: np.ndarray, h: np.ndarray) -> bool:
    n = H.shape[1]
    for i in range(n):
        for sign in (1.0, -1.0):
            c = np.zeros(n)
            c[i] = sign
            res = linprog(c, A_ub=H, b_ub=h, bounds=(None, None))
            if res.status == 3:
                return False
    return True


def check_control_invariance(problem: HCMPCProblem | OptimalControlProblem,
                             constraint: Constraint | None = None,
                             tol: float = 1e-9) -> InvarianceCheck:
    """Check Assumption 2: is ``X1`` control invariant for ``U``?

    Parameters
    ----------
    problem : HCMPCProblem or OptimalControlProblem
        Supplies the dynamics and ``U``; for an HCMPCProblem the set is ``X1``,
        for an OptimalControlProblem the first segment's constraint.
    constraint : Constraint, optional
        Check this set instead.
    tol : float
        Feasibility tolerance, relative to ``1 + max |h|``.

    Returns
    -------
    InvarianceCheck
    """
    if constraint is None:
        if isinstance(problem, HCMPCProblem):
            constraint = problem.X1
        else:
            constraint = problem.schedule.segments[0].constraint
    if constraint is None:
        return _not_applicable("the set is the whole domain (no constraint): trivially invariant")
    dyn = problem.dynamics
    if not isinstance(dyn, LinearDynamics):
        return _not_applicable("the one-step check needs linear dynamics x+ = A x + B u")
    if constraint.links_previous:
        return _not_applicable(
            "X1 contains a constraint linking consecutive states (a CBF); the one-step "
            "vertex check applies to state sets only"
        )
    rows = _rows(constraint)
    if rows is None:
        return _not_applicable("X1 is not polyhedral (box, polytope or their intersection)")
    H, h = rows
    if H.shape[0] == 0 or not _bounded(H, h):
        return _not_applicable("X1 is unbounded; the vertex check needs a bounded polytope")
    U = problem.inputs
    U_rows = U.affine_rows()
    Hu, hu = U_rows.E, U_rows.e
    scale = 1.0 + float(np.max(np.abs(h)))
    verts = _vertices(H, h, tol)
    if verts is None:
        return _not_applicable(
            f"too many facets to enumerate the vertices of X1 ({H.shape[0]} rows in {H.shape[1]} dimensions)"
        )
    if verts.shape[0] == 0:
        return _not_applicable("X1 has no vertices (empty or degenerate polytope)")
    method = "interval-endpoints" if H.shape[1] == 1 else "polytope-vertices"
    A, B = dyn.A, dyn.B
    nu = B.shape[1]
    for v in verts:
        # min t  s.t.  H (A v + B u) - h <= t,  Hu u <= hu   (variables u, t)
        c = np.zeros(nu + 1)
        c[-1] = 1.0
        A_ub = np.vstack([
            np.hstack([H @ B, -np.ones((H.shape[0], 1))]),
            np.hstack([Hu, np.zeros((Hu.shape[0], 1))]),
        ])
        b_ub = np.concatenate([h - H @ A @ v, hu])
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * (nu + 1))
        if res.status != 0:
            return _not_applicable(f"LP at vertex {v.tolist()} failed: {res.message}")
        if res.fun > tol * scale:
            return InvarianceCheck(
                False,
                f"from x = {np.round(v, 12).tolist()} in X1 no input in U keeps A x + B u in X1 "
                f"(the best input misses a row by {res.fun:.6g})",
                method,
                witness=v,
                margin=float(res.fun),
                vertices=int(verts.shape[0]),
            )
    return InvarianceCheck(
        True,
        f"each of the {verts.shape[0]} vertices of X1 has an input in U that keeps A x + B u in "
        "X1; X1 is convex and Pre(X1) is convex, so X1 is control invariant",
        method,
        vertices=int(verts.shape[0]),
    )
