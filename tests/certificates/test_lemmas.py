"""Lemma 2 / Lemma 6 identities and Lemma 4 / Lemma 7 inequalities, numerically."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost, simulate
from hcmpc.certificates import decompose
from hcmpc.examples import double_integrator, scalar

SCALAR = {(N, Nt): HCMPC(scalar.problem(N, Nt)) for N, Nt in [(5, 3), (6, 3), (9, 4), (4, 2)]}


def check_identities(mpc, x):
    N, Nt = mpc.N, mpc.Ntilde
    d = decompose(mpc, x)
    # Lemma 2 (lem:eqVNtilde): HC tail cost from x_s equals V_{Nt-1}(x_s)
    tail_cost = d.hc.stage_costs[N - Nt + 1:].sum()
    assert tail_cost == pytest.approx(d.short_s.value, rel=1e-8, abs=1e-12)
    # Lemma 6 (lem:eqVNNtilde): HC cost at x_{k+1} from x_p equals V_Nt^Nt(x_p)
    tail_next = d.hc_next.stage_costs[N - Nt:].sum()
    assert tail_next == pytest.approx(d.tail_p.value, rel=1e-8, abs=1e-12)
    if Nt <= N - 1:
        decrement = d.hc.value - d.hc_next.value
        # Lemma 4 (eq:lem4) and Lemma 7 (eq:diff_val_func_lbd)
        lower = d.lambda0 - (d.tail_s.value - d.short_s.value)
        upper = d.lambda0 - (d.tail_p.value - d.short_p.value)
        scale = 1e-9 * max(1.0, d.hc.value)
        assert lower <= decrement + scale
        assert decrement <= upper + scale


@given(st.sampled_from(sorted(SCALAR)), st.floats(-5.0, 5.0))
def test_scalar_lemmas(pair, x):
    check_identities(SCALAR[pair], np.array([x]))


DI = {Nt: HCMPC(double_integrator.problem(10, Nt)) for Nt in (2, 5, 9)}
DI_STATES = simulate(DI[5], double_integrator.X0, 40).states  # feasible states with CBFs active


@given(st.sampled_from(sorted(DI)), st.integers(0, 39), st.floats(0.0, 1.0))
def test_double_integrator_lemmas(Nt, k, t):
    # convex combinations of consecutive closed-loop states stay feasible
    x = (1 - t) * DI_STATES[k] + t * DI_STATES[k + 1]
    check_identities(DI[Nt], x)


@given(
    a=st.floats(0.5, 1.8), b=st.floats(0.5, 2.0), q=st.floats(0.1, 10.0), r=st.floats(0.1, 20.0),
    x1=st.floats(1.0, 5.0), N=st.integers(3, 7), data=st.data(),
)
def test_random_scalar_lemmas(a, b, q, r, x1, N, data):
    Nt = data.draw(st.integers(2, N - 1))
    u_max = max(1.0, abs(a - 1.0) * x1 / b) * 1.2
    problem = HCMPCProblem(LinearDynamics([[a]], [[b]]), QuadraticCost([[q]], [[r]]),
                           Box([-u_max], [u_max]), Box([-x1], [x1]), Box([-3 * x1], [3 * x1]), N, Nt)
    x = data.draw(st.floats(-x1, x1))
    check_identities(HCMPC(problem), np.array([x]))
