"""A proven bound is never beaten by an independent search (issue 31 item 2, a real instance).

The issue's held-out 3-D instance had ``X1`` with the origin 0.014 from a facet; its
alpha_rdp was "proven" 0.026 above a value attained in ``X1``. :func:`off_centre` builds
the same kind (the maximal control invariant subset of a box whose face ``x_1 <= 0.014``
passes near the origin). At commit 84a66a4 its ``rdp`` inf side was proven at
-0.98857443 while the independent evaluator attains -0.98857726 at a state of ``X1``
(the Bernstein test accepted coefficients up to ``1e-12`` of their magnitudes above
zero); now round-off counts against the claim and the side is left unproven with a bound
below every attained value.
"""

from __future__ import annotations

import numpy as np
import pytest
from independent import CLAIMS, LQInstance, dense_search

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc.certificates import certify
from hcmpc.checks import check_control_invariance
from hcmpc.sets._polyhedra import vertices
from hcmpc.sets.invariant import InvariantSetOptions, control_invariant_set


def off_centre(seed: int, gap: float = 0.014, nx: int = 3, N: int = 5, Nt: int = 2):
    """Unstable-ish 3-D instance; ``X1`` the maximal control invariant subset of a box with
    ``x_1 <= gap`` (so the origin lies about ``gap`` from a facet of ``X1``)."""
    rng = np.random.default_rng(seed)
    for _ in range(40):
        A = np.eye(nx) + 0.4 * rng.normal(size=(nx, nx))
        A *= rng.uniform(1.0, 1.2) / max(abs(np.linalg.eigvals(A)))
        B = rng.normal(size=(nx, 1))
        w = rng.uniform(0.6, 2.0, size=nx)
        hi = w.copy()
        hi[0] = gap
        U = Box([-rng.uniform(0.4, 1.5)], [rng.uniform(0.4, 1.5)])
        try:
            res = control_invariant_set(LinearDynamics(A, B), Box(-w, hi), U,
                                        InvariantSetOptions(max_iterations=30, max_facets=24))
        except Exception:  # noqa: BLE001 - an unbounded or failed iterate: the next draw
            continue
        if not res.verified:
            continue
        outer = np.max(np.abs(vertices(res.H, res.h)), axis=0)
        M = rng.normal(size=(nx, nx))
        try:
            problem = HCMPCProblem(LinearDynamics(A, B), QuadraticCost(
                np.eye(nx) + M @ M.T / nx, np.eye(1)), U, res.polytope("X1"),
                Box(-2.5 * outer, 2.5 * outer, name="X2"), N, Nt)
        except Exception:  # noqa: BLE001
            continue
        if check_control_invariance(problem).invariant is True:
            return problem
    raise RuntimeError(f"no instance for seed {seed}")


@pytest.mark.parametrize("seed", [1])
def test_no_attained_value_beats_a_bound_of_an_off_centre_instance(seed):
    problem = off_centre(seed)
    distance = float(np.min(problem.X1.h / np.linalg.norm(problem.X1.H, axis=1)))
    assert distance == pytest.approx(0.014, rel=1e-6)
    report = certify(HCMPC(problem), simulate=False, time_limit=120)
    inst = LQInstance.from_problem(problem)
    sides = {"alpha_rdp": report.evidence.ratios["rdp"].inf,
             "alpha_implicit": report.evidence.ratios["implicit_alpha"].sup}
    res = dense_search(inst, {n: CLAIMS[n] for n in sides}, per_axis=9, per_edge=6,
                       per_facet=6, starts=2, nm_evals=40, edge_evals=15, seed=seed,
                       extra=[s.witness_state for s in sides.values()
                              if s.witness_state is not None])
    for name, side in sides.items():
        bound = side.value if name == "alpha_rdp" else 1.0 - side.value  # as alpha
        worst, x = res.worst[name]
        assert bound <= worst + 1e-9 * (1.0 + abs(worst)), (name, bound, worst, x.tolist())
        if side.proven:
            assert worst - bound <= report.evidence.tolerance * (1.0 + 1e-6)
