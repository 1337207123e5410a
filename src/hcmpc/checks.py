"""Up-front checks of the paper's standing assumptions.

:func:`check_control_invariance` tests Assumption 2 (``X1`` is control
invariant for ``U``): for every ``x`` in ``X1`` some ``u`` in ``U`` keeps
``f(x, u)`` in ``X1``. For linear dynamics and a polyhedral ``X1`` the set

.. math:: \\mathrm{Pre}(X_1) = \\{x : \\exists u \\in U,\\ A x + B u \\in X_1\\}

is convex (a projection of a polyhedron), so ``X1 ⊆ Pre(X1)`` holds exactly
when every vertex of ``X1`` lies in ``Pre(X1)``: one LP per vertex. In one
dimension the vertices are the two ends of the interval. Other cases
(nonlinear dynamics or sets, CBF constraints, unbounded ``X1``) are not
decided and return ``invariant=None`` with the reason; so is data beyond
the range of double-precision LPs (entries or images above ``1e12``).

Vertices come from :func:`hcmpc.sets._polyhedra.vertices` (Qhull or cddlib),
and the per-vertex LPs are solved by HiGHS together as one block-diagonal LP.
:func:`hcmpc.sets.invariant.control_invariant_set` computes a set that passes
this check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.sets import Constraint
from hcmpc.sets import _polyhedra as poly


@dataclass(frozen=True)
class InvarianceCheck:
    """Result of :func:`check_control_invariance`.

    Attributes
    ----------
    invariant : bool or None
        True: ``X1`` is control invariant; False: it is not (``witness`` is a
        state of ``X1`` from which no input keeps the next state in ``X1``);
        None: the check does not apply or cannot be decided (``reason`` says why).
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


def _not_applicable(reason: str) -> InvarianceCheck:
    return InvarianceCheck(None, reason, "not-applicable")


def _construction(constraint: Constraint) -> str:
    """How ``constraint`` was computed, when it comes from :func:`control_invariant_set`."""
    result = getattr(constraint, "result", None)
    summary = getattr(result, "summary", None)
    if not callable(summary):
        return ""
    return f" (X1 was computed as a control invariant set: {summary()})"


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
    try:
        return _vertex_check(dyn, problem.inputs, constraint, tol)
    except poly.NumericalRangeError as err:
        return _not_applicable(f"not decided: {err}")


def _vertex_check(dyn: LinearDynamics, U: Constraint, constraint: Constraint,
                  tol: float) -> InvarianceCheck:
    rows = poly.polyhedral_rows(constraint)
    if rows is None:
        return _not_applicable("X1 is not polyhedral (box, polytope or their intersection)")
    H, h = rows
    if H.shape[0] == 0 or not poly.is_bounded(H, h):
        return _not_applicable("X1 is unbounded; the vertex check needs a bounded polytope")
    U_rows = poly.polyhedral_rows(U)
    if U_rows is None:
        return _not_applicable("U is not polyhedral (box or polytope)")
    scale = 1.0 + float(np.max(np.abs(h)))
    verts = poly.vertices(H, h)
    if verts.shape[0] == 0:
        return _not_applicable("X1 has no vertices (empty polytope)")
    method = "interval-endpoints" if H.shape[1] == 1 else "polytope-vertices"
    margins, _ = poly.step_margins(dyn.A, dyn.B, verts, (H, h), U_rows)
    failed = np.nonzero(~np.isfinite(margins))[0]
    if failed.size:
        v = verts[failed[0]]
        return _not_applicable(f"not decided: the LP at vertex {v.tolist()} failed")
    worst = int(np.argmax(margins))
    if margins[worst] > tol * scale:
        v = verts[worst]
        return InvarianceCheck(
            False,
            f"from x = {np.round(v, 12).tolist()} in X1 no input in U keeps A x + B u in X1 "
            f"(the best input misses a row by {margins[worst]:.6g})",
            method,
            witness=v,
            margin=float(margins[worst]),
            vertices=int(verts.shape[0]),
        )
    return InvarianceCheck(
        True,
        f"each of the {verts.shape[0]} vertices of X1 has an input in U that keeps A x + B u in "
        "X1; X1 is convex and Pre(X1) is convex, so X1 is control invariant"
        + _construction(constraint),
        method,
        vertices=int(verts.shape[0]),
    )
