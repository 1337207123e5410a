"""``omega >= 0`` by construction (:mod:`hcmpc.certificates.formulas.structural`, issue 22 item 3).

On instances whose true infimum of the implicit omega is 0 (attained towards the origin) the
global evidence proves only a bound slightly below 0; the structural argument certifies 0,
and the independent evaluator (:mod:`independent`, no hcmpc solver code) finds no state where
either omega's ratio is below 0.
"""

from __future__ import annotations

import numpy as np
import pytest
from independent import CLAIMS, Case, LQInstance, certified_case, dense_search

from hcmpc import Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc.certificates.evidence.evidence import Evidence, Side
from hcmpc.certificates.formulas.structural import omega_floor
from hcmpc.certificates.report import theorems

#: solver accuracy of the independent ratios (they are O(1))
TOL = 1e-8
#: instances whose omega_implicit the evidence alone left below 0 (within its tolerance; Case 22
#: is proven at 6.2e-7 >= 0 by the evidence alone since issue 31, the search attains 8.36e-7)
AT_ZERO = [Case(5, 3, 1, 4, 2, "polytope"), Case(22, 3, 1, 4, 2, "polytope"),
           Case(24, 3, 2, 4, 2, "polytope")]
SEARCH = {"per_axis": 5, "per_edge": 3, "per_facet": 3, "starts": 1, "nm_evals": 20,
          "edge_evals": 10}


@pytest.mark.parametrize("case", AT_ZERO, ids=lambda c: c.label)
def test_omega_at_zero_is_certified_and_independently_nonnegative(case):
    problem, _, report = certified_case(case)
    inst = LQInstance.from_problem(problem)
    names = ("omega_implicit", "omega_rdp")
    found = dense_search(inst, {n: CLAIMS[n] for n in names}, seed=case.seed, **SEARCH)
    for name in names:
        c = report[name]
        assert c.status == "certified", (name, c.reason)
        # the structural 0, or (since issue 31's tangent-plane proofs close the gap on
        # Case 22) a value >= 0 the evidence proves alone, never beaten by the search below
        assert (c.value == 0.0 and "by construction" in c.reason) or c.reason == ""
        assert c.witness_value is not None and c.witness_value >= 0.0
        evidence_side = report.evidence.ratios[CLAIMS[name].ratio].side(
            "inf" if name == "omega_implicit" else "sup")
        assert evidence_side.proven
        worst, x = found.worst[name]
        assert worst >= -TOL, (name, worst, x)  # nothing below the certified 0
        assert c.value <= worst + TOL, (name, c.value, worst, x)  # nor below the value
        assert worst <= 1e-5, (name, worst)  # and the true infimum is 0 within the tolerance


def _evidence(value: float, witness: float, proven: bool = True) -> Evidence:
    ev = Evidence("global", tolerance=1e-6)
    ev["implicit_omega"].inf = Side("inf", value, witness, np.zeros(2), proven=proven)
    ev["rdp"].sup = Side("sup", 1.0 - value, 1.0 - witness, np.zeros(2), proven=proven)
    return ev


@pytest.mark.parametrize("floor, value, witness, proven, status", [
    ("the argument", -5e-7, 3e-8, True, "certified"),
    ("", -5e-7, 3e-8, True, "not certified"),  # without the argument the evidence decides
    ("the argument", -5e-7, -1e-3, True, "not certified"),  # an attained value < 0 contradicts it
    # a gap the evidence did not close (the 5-D hard instance: -0.0195, attained 1.6e-10)
    ("the argument", -0.0195, 1.6e-10, False, "certified"),
    ("", -0.0195, 1.6e-10, False, "not certified"),
    # an unbounded safe side (the budget ran out on a branch, the 6-D hard instance at N = 5)
    ("the argument", -np.inf, 3e-8, False, "certified"),
])
def test_floor_only_with_the_argument_and_a_consistent_witness(floor, value, witness, proven,
                                                                status):
    ev = _evidence(value, witness, proven)
    omega = theorems.implicit(ev, 5, 3, floor)["omega_implicit"]
    rdp = theorems.rdp(ev, floor)["omega_rdp"]
    for c in (omega, rdp):
        assert c.status == status, c.reason
        assert (c.value == 0.0) == (status == "certified")


def test_an_unbounded_side_without_the_argument_is_not_applicable():
    ev = _evidence(-np.inf, 3e-8, False)
    assert theorems.implicit(ev, 5, 3, "")["omega_implicit"].status == "not applicable"


def test_floor_needs_x1_inside_x2():
    kw = {"dynamics": LinearDynamics(A=[[1.1]], B=[[1.0]]), "cost": QuadraticCost(Q=[[1.0]], R=[[1.0]]),
          "inputs": Box([-1.0], [1.0]), "X1": Box([-1.0], [1.0]), "N": 4, "Ntilde": 2}
    assert "X1 ⊆ X2" in omega_floor(HCMPCProblem(X2=Box([-2.0], [2.0]), **kw))
    assert omega_floor(HCMPCProblem(X2=None, **kw))
    outside = HCMPCProblem(X2=Box([-0.5], [0.5]), check_inclusion=False, **kw)
    assert omega_floor(outside) == ""
