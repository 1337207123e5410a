"""Closed loops obey the global a priori certificates (Lemma 1 and Proposition 2).

On random certified instances (the cases of ``test_global_crosscheck``), closed loops
from every vertex of ``X1`` and from every certificate's witness state satisfy

- ``J <= V / alpha`` for each certified alpha (eq:alpha), and
- ``J >= V / (1 - omega)`` for each certified omega (eq:clbd), where the run converged
  (``run.truncated`` False; the telescoping sum needs ``V(x_k) -> 0``),
- the run converges when an alpha is certified (Lemma 2: ``alpha > 0`` gives
  ``V(x_k) -> 0``; 400 steps to ``||x|| <= 1e-9``),

with ``V = mpc.solve(x0).value`` and ``J`` the simulated closed-loop cost.
"""

from __future__ import annotations

import numpy as np
import pytest
from independent import Case, LQInstance, certified_case

from hcmpc import simulate

PAIRS = (("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit"))
#: relative round-off allowance of J against a bound
REL = 1e-7

CASES = [
    Case(11, 2, 1, 4, 2, "box"),
    Case(7, 2, 1, 4, 2, "cis"),
    Case(4, 2, 1, 6, 2, "cis"),
    Case(6, 2, 1, 6, 4, "polytope"),
    Case(5, 3, 1, 4, 2, "polytope"),
]


def starts(problem, report) -> list[np.ndarray]:
    inst = LQInstance.from_problem(problem)
    pts = list(inst.X1.vertices())
    for a, o in PAIRS:
        for name in (a, o):
            w = report[name].witness_state
            if w is not None:
                pts.append(np.asarray(w, float))
    return pts


@pytest.mark.parametrize("case", CASES, ids=lambda c: getattr(c, "label", None))
def test_closed_loops_respect_certified_bounds(case):
    problem, mpc, report = certified_case(case)
    assert report.method == "global"
    alphas = {a: report[a].value for a, _ in PAIRS if report[a].status == "certified"}
    omegas = {o: report[o].value for _, o in PAIRS if report[o].status == "certified"}
    assert alphas or omegas, f"{case.label}: nothing certified"
    checked = 0
    for x0 in starts(problem, report):
        V = mpc.solve(x0).value
        run = simulate(mpc, x0, 400, tol=1e-9)
        assert run.success, (case.label, x0.tolist(), run.status)
        J = run.closed_loop_cost
        if alphas:  # Lemma 2: a certified alpha > 0 makes the closed loop converge
            assert not run.truncated, (case.label, sorted(alphas), x0.tolist(), run.status)
        for name, alpha in alphas.items():
            assert J <= V / alpha * (1 + REL), (case.label, name, alpha, x0.tolist(), V, J)
            checked += 1
        if not run.truncated:
            for name, omega in omegas.items():
                assert J >= V / (1 - omega) * (1 - REL), (case.label, name, omega, x0.tolist(),
                                                          V, J)
                checked += 1
    assert checked


def test_equilibrium_vertex_certifies_no_alpha():
    """A vertex of the maximal control invariant X1 that is a closed-loop equilibrium.

    At ``v = (-0.96822, -0.25061)`` of ``Case(3, 2, 1, 6, 4, "cis")`` the only admissible
    input holds the state at ``v``, so ``J(v)`` is infinite and alpha is 0 in theory
    (discrepancy 1 of ``test_global_crosscheck``): no alpha may be certified, and the closed
    loop from ``v`` indeed does not converge.
    """
    problem, mpc, report = certified_case(Case(3, 2, 1, 6, 4, "cis"))
    for alpha, _ in PAIRS:
        assert report[alpha].status != "certified", (alpha, report[alpha])
    vertex = min(LQInstance.from_problem(problem).X1.vertices(),
                 key=lambda v: np.linalg.norm(v - np.array([-0.968222140215818,
                                                            -0.250610569208067])))
    assert np.linalg.norm(vertex - np.array([-0.968222140215818, -0.250610569208067])) < 1e-6
    run = simulate(mpc, vertex, 100, tol=1e-9)
    assert not (run.success and not run.truncated), run.status
