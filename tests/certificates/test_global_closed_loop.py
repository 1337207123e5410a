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
from scipy.optimize import linprog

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
    input ``u*`` (``A v + B u in X1``, ``u in U``: an interval of width 0, by two LPs) maps
    ``v`` onto itself, and the controller applies it. The exact closed loop from ``v`` then
    stays at ``v`` with stage cost ``l(v, u*) > 0`` at every step, so ``J(v)`` is infinite
    and ``V(v) / J(v) = 0``: no alpha > 0 can satisfy eq:alpha there (discrepancy 1 of
    ``test_global_crosscheck``), and none may be certified.

    The equilibrium is checked from the data, not by simulating it: the fixed point is
    unstable, so a simulated closed loop leaves it after a few steps by round-off (how soon
    depends on the BLAS and the QP solver's version), which says nothing about ``J(v)``.
    """
    problem, mpc, report = certified_case(Case(3, 2, 1, 6, 4, "cis"))
    for alpha, _ in PAIRS:
        assert report[alpha].status != "certified", (alpha, report[alpha])
    inst = LQInstance.from_problem(problem)
    target = np.array([-0.968222140215818, -0.250610569208067])
    vertex = min(inst.X1.vertices(), key=lambda v: np.linalg.norm(v - target))
    assert np.linalg.norm(vertex - target) < 1e-6
    assert inst.nu == 1
    # inputs that keep the next state in X1: {u in U : H (A v + B u) <= h}
    rows = np.vstack([inst.X1.H @ inst.B, inst.U.H])
    rhs = np.concatenate([inst.X1.h - inst.X1.H @ inst.A @ vertex, inst.U.h])
    ends = [linprog([sign], A_ub=rows, b_ub=rhs, bounds=[(None, None)]) for sign in (1.0, -1.0)]
    assert all(end.status == 0 for end in ends), [end.message for end in ends]
    low, high = (float(end.x[0]) for end in ends)
    assert high - low <= 1e-9 * (1.0 + abs(low)), (low, high)
    u_star = np.array([0.5 * (low + high)])
    assert np.linalg.norm(inst.A @ vertex + inst.B @ u_star - vertex) <= 1e-9
    assert inst.stage(vertex, u_star) > 1e-3  # J(v) = sum over infinitely many equal steps
    law = mpc.solve(vertex)
    assert law.success and np.allclose(law.inputs[0], u_star, atol=1e-6), law.inputs[0]
    assert 0.0 < law.value < np.inf
