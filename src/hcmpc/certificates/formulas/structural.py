"""Bounds that hold by construction of the problems: ``omega_implicit >= 0``, ``omega_rdp >= 0``.

Both follow from the definitions eq:VN_Ntilde and eq:VN alone (docs/certificates.md,
"omega at 0"), for every state, with no evidence:

1. ``V_Nt^Nt(y) >= V_{Nt-1}(y)`` for every ``y`` where the left side is finite. The first
   ``Nt - 1`` inputs of the optimiser of ``V_Nt^Nt(y)`` are feasible for ``V_{Nt-1}(y)``:
   inputs in ``U``, ``x_1`` in ``X1`` (eq:cbf_constr with ``N = Nt``) and so in ``X2``,
   ``x_2 .. x_{Nt-1}`` in ``X2`` (eq:ctr2), the constraints of eq:VN; their cost is
   ``V_Nt^Nt(y)`` minus its last stage cost, which is ``>= 0`` (Assumption pdc). Hence
   the numerator of opt_omega is ``>= 0`` and, with ``lambda_0 > 0`` for ``x_k != 0``,
   ``omega_implicit >= 0`` (Lemma 5).
2. ``V_N^Nt(x_k) - V_N^Nt(x_{k+1}) <= lambda_0`` for ``2 <= Nt <= N``: the inputs
   ``u_h^*(0|x_k)``, then ``u_h^*(0..N-Nt-1|x_{k+1})``, then the optimiser of
   ``V_{Nt-1}(x_p)`` (``x_p = x_h^*(N-Nt|x_{k+1})``) are feasible for eq:VN_Ntilde at
   ``x_k`` and cost ``lambda_0 + V_N^Nt(x_{k+1}) - [V_Nt^Nt(x_p) - V_{Nt-1}(x_p)]`` at most
   (Lemma 6, eq:diff_val_func_lbd); by 1 the bracket is ``>= 0``. So the sup of the RDP
   ratio is at most 1 and ``omega_rdp`` of eq:dyn_prog_2 is ``>= 0``.

The argument needs ``l >= 0`` (a :class:`~hcmpc.models.QuadraticCost` is checked positive
definite) and ``X1 ⊆ X2`` (verified by LPs for polyhedral sets); :func:`omega_floor`
returns it only when both are established.
"""

from __future__ import annotations

from hcmpc.models.costs import QuadraticCost
from hcmpc.problem import HCMPCProblem, _polyhedral_outer
from hcmpc.sets.polyhedral import polytope_contains

#: the argument as quoted in a certificate's reason
ARGUMENT = ("V_Nt^Nt(y) >= V_{Nt-1}(y) for every y by eq:VN_Ntilde and eq:VN (the first Nt-1 "
            "inputs of V_Nt^Nt are feasible for V_{Nt-1}: x_1 in X1 ⊆ X2, and the dropped last "
            "stage cost is >= 0), so opt_omega's numerator is >= 0 and, with Lemma 6, "
            "V(x_k) - V(x_{k+1}) <= lambda_0")


def omega_floor(problem: HCMPCProblem) -> str:
    """Why ``omega_implicit, omega_rdp >= 0`` hold for ``problem``, or ``""`` if not established.

    Parameters
    ----------
    problem : HCMPCProblem

    Returns
    -------
    str
        :data:`ARGUMENT` with what it rests on, or ``""`` when the stage cost is not a
        (positive definite) quadratic or ``X1 ⊆ X2`` cannot be verified.
    """
    if not isinstance(problem.cost, QuadraticCost):
        return ""
    if problem.X2 is None:
        inclusion = "X2 is the unconstrained domain"
    elif problem.inclusion_checked:
        inclusion = "X1 ⊆ X2 verified by LPs"
    else:
        inner, _ = _polyhedral_outer(problem.X1)
        outer, outer_exact = _polyhedral_outer(problem.X2)
        if inner is None or outer is None or not outer_exact:
            return ""
        ok, _ = polytope_contains(inner, outer)
        if not ok:
            return ""
        inclusion = "X1 ⊆ X2 verified by LPs"
    return f"{ARGUMENT} (Q, R positive definite; {inclusion})"
