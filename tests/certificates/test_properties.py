"""Property: whenever the a priori certificates are admissible, closed loops obey them."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost, simulate
from hcmpc.certificates import certify

PAIRS = [("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit")]


def check_closed_loops(mpc, report, starts):
    for a_name, o_name in PAIRS:
        a, o = report[a_name], report[o_name]
        if a.admissible and o.admissible:
            assert a.value <= 1 - o.value + 1e-9
    for x0 in starts:
        V = mpc.solve(x0).value
        run = simulate(mpc, x0, 400, tol=1e-9)
        assert run.success
        J = run.closed_loop_cost
        for a_name, o_name in PAIRS:
            a, o = report[a_name], report[o_name]
            if a.admissible:
                assert V / a.value >= J * (1 - 1e-7), (a_name, a.value, V, J)
            if a.admissible and o.admissible:
                assert J >= V / (1 - o.value) * (1 - 1e-7), (o_name, o.value, V, J)


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(0.6, 1.8), b=st.floats(0.5, 2.0), q=st.floats(0.2, 5.0), r=st.floats(0.1, 20.0),
    x1=st.floats(1.0, 5.0), ratio=st.floats(1.2, 4.0), N=st.integers(3, 8), data=st.data(),
)
def test_random_scalar(a, b, q, r, x1, ratio, N, data):
    Nt = data.draw(st.integers(2, N - 1))
    # strictly more than the holding input at the edge of X1: invariance with margin
    u_max = max(0.5, abs(a - 1.0) * x1 / b) * data.draw(st.floats(1.05, 2.0))
    problem = HCMPCProblem(LinearDynamics([[a]], [[b]]), QuadraticCost([[q]], [[r]]),
                           Box([-u_max], [u_max]), Box([-x1], [x1]),
                           Box([-ratio * x1], [ratio * x1]), N, Nt)
    mpc = HCMPC(problem)
    report = certify(mpc, baseline=False, simulate=False)
    assert report.method == "exact"
    check_closed_loops(mpc, report, [np.array([x1]), np.array([-0.7 * x1]), np.array([0.3 * x1])])


@settings(max_examples=5, deadline=None)  # each example partitions X1 (global method)
@given(
    entries=st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4), q=st.floats(0.5, 5.0),
    r=st.floats(0.1, 5.0), N=st.integers(3, 6), data=st.data(),
)
def test_random_two_state(entries, q, r, N, data):
    Nt = data.draw(st.integers(2, N - 1))
    A = np.eye(2) + np.array(entries).reshape(2, 2)
    x1 = 2.0
    # u = (I - A) x holds any state of X1 when U is large enough: X1 is control invariant
    u_max = max(0.5, np.abs(np.eye(2) - A).sum(axis=1).max() * x1) * 1.1
    problem = HCMPCProblem(LinearDynamics(A, np.eye(2)), QuadraticCost(q * np.eye(2), r * np.eye(2)),
                           Box([-u_max] * 2, [u_max] * 2), Box([-x1] * 2, [x1] * 2),
                           Box([-3 * x1] * 2, [3 * x1] * 2), N, Nt)
    mpc = HCMPC(problem)
    report = certify(mpc, baseline=False, simulate=False)
    assert report.method == "global" and report.n_states >= 1
    starts = [np.array([x1, -x1]), np.array([0.5, 1.5]), np.array([-x1, -0.3])]
    check_closed_loops(mpc, report, starts)
