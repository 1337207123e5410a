"""``X1 ⊆ X2`` as constraints on a predicted state *and its predecessor*: every row, CBF rows too.

A constraint of hcmpc reads a predicted state ``x_j`` and, for CBF conditions, the one
before it: rows ``E_prev x_{j-1} + E x_j <= e`` (:class:`~hcmpc.sets.base.AffineRows`).
Replacing ``X1`` by ``X2`` on a state keeps a trajectory feasible only when every pair
``(x_{j-1}, x_j)`` that satisfies all rows of ``X1`` satisfies all rows of ``X2``, the
linking rows of ``X2`` included, whatever the predecessor (it is the measured or an earlier
predicted state). :func:`pair_inclusion` checks exactly that with one LP per row of
``X2``: the supremum of the row over the pairs allowed by ``X1``. A CBF part of ``X2`` that
``X1`` lacks leaves that supremum unbounded (the predecessor is free), so the inclusion fails.
"""

from __future__ import annotations

import numpy as np

from hcmpc.sets.base import AffineRows, Constraint

#: absolute slack of a row's supremum over its bound (LP round-off)
TOL = 1e-9


def pair_rows(constraint: Constraint) -> AffineRows | None:
    """All rows of ``constraint`` over ``(x_prev, x)``, or None where a part is not affine."""
    if not constraint.is_affine:
        return None
    try:
        return constraint.affine_rows()
    except TypeError:
        return None


def pair_inclusion(inner: Constraint, outer: Constraint | None,
                   tol: float = TOL) -> tuple[bool, str]:
    """Whether every ``(x_prev, x)`` allowed by ``inner`` is allowed by ``outer``, and why not.

    ``outer = None`` is the unconstrained domain (the inclusion holds). A non-affine part
    of either set cannot be verified by LPs: the inclusion is reported as not established.

    Returns
    -------
    (bool, str)
        The verdict and, when it fails, the row of ``outer`` that does (or what cannot be
        verified).
    """
    from scipy.optimize import linprog

    if outer is None:
        return True, ""
    rows_in, rows_out = pair_rows(inner), pair_rows(outer)
    if rows_in is None or rows_out is None:
        which = "X1" if rows_in is None else "X2"
        return False, f"{which} has a part that is not affine, so X1 ⊆ X2 cannot be verified"
    A_ub = np.hstack([rows_in.E_prev, rows_in.E])
    for i in range(rows_out.count):
        c = -np.concatenate([rows_out.E_prev[i], rows_out.E[i]])
        kind = "CBF row" if np.any(rows_out.E_prev[i] != 0.0) else "row"
        res = linprog(c, A_ub=A_ub, b_ub=rows_in.e, bounds=(None, None))
        if res.status == 3:
            return False, (f"{kind} {i} of X2 is unbounded over the states (and predecessors) "
                           "X1 allows: X1 lacks it")
        if res.status != 0:
            return False, f"the LP of {kind} {i} of X2 failed: {res.message}"
        if -res.fun > rows_out.e[i] + tol * (1.0 + abs(rows_out.e[i])):
            return False, (f"{kind} {i} of X2 reaches {-res.fun:.6g} > {rows_out.e[i]:.6g} on "
                           "the states (and predecessors) X1 allows")
    return True, ""
