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
definite), global optima of the problems it compares (linear dynamics and affine
constraints: convex QPs, so the solvers' optima are the global ones) and ``X1 ⊆ X2`` for
every row of ``X2``, its CBF rows included (:func:`hcmpc.sets.inclusion.pair_inclusion`:
the first state of ``V_{Nt-1}`` must satisfy ``X2``'s CBF condition on the measured
state, which ``X1`` alone need not imply); :func:`omega_floor` returns it only when all
are established.
"""

from __future__ import annotations

from hcmpc.models.costs import QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets.inclusion import pair_inclusion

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
        (positive definite) quadratic, the problems are not convex QPs (nonlinear dynamics
        or a non-affine constraint: their optima need not be global), or ``X1 ⊆ X2`` cannot
        be verified for every row of ``X2``, CBF rows included.
    """
    return omega_floor_why(problem)[0]


def omega_floor_why(problem: HCMPCProblem) -> tuple[str, str]:
    """``(argument, "")`` as :func:`omega_floor`, or ``("", why it is not established)``."""
    if not isinstance(problem.cost, QuadraticCost):
        return "", "the stage cost is not a positive definite quadratic"
    sets = [("U", problem.inputs), ("X1", problem.X1), ("X2", problem.X2)]
    if not problem.dynamics.is_linear or not all(s is None or s.is_affine for _, s in sets):
        return "", ("the problems are not convex QPs (nonlinear dynamics or constraints), so "
                    "their solutions need not be global optima")
    ok, why = pair_inclusion(problem.X1, problem.X2)
    if not ok:
        return "", f"X1 ⊆ X2 does not hold for every row of X2: {why}"
    inclusion = ("X2 is the unconstrained domain" if problem.X2 is None else
                 "X1 ⊆ X2 verified by LPs for every row of X2, CBF rows included")
    return f"{ARGUMENT} (Q, R positive definite; convex QPs; {inclusion})", ""
