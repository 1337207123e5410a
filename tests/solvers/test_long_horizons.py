"""Long horizons with unstable dynamics: correct values and feasible predicted states (issue 14).

The reference values come from an independent multiple-shooting NLP written
here with CasADi (states and inputs as decision variables, IPOPT at 1e-12),
not from hcmpc's transcription.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hcmpc import HCMPC
from hcmpc.certificates.bounds.mpqp import ExplicitSolver, feasible_interval
from hcmpc.examples import double_integrator, scalar
from hcmpc.models import LinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box
from hcmpc.solution import Status
from hcmpc.solvers import build_solver
from hcmpc.transcription.condensed import condense, plain_condition_bound

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: V_N^4(5) of the scalar example for every N >= 60 (issue 14; the reference solve below agrees)
V_SCALAR = 543.40256317805
#: interpreted fatrop / ipopt-compiled: no C compile in the test suite (compiled at N = 200
#: takes about a minute; the compiled path is tested at short horizons)
NO_COMPILE = {"fatrop": {"compile": False}, "ipopt-compiled": {"compile": False}}


def reference(A, B, Q, R, x0, N, Ntilde, x1, x2, umax):
    """Independent multiple-shooting solve of eq:VN_Ntilde with box sets (IPOPT, tol 1e-12).

    States and inputs are the NLP's variables (boxes as variable bounds), the
    dynamics its equality constraints. Returns ``(V, states)`` or ``None`` when
    IPOPT does not converge (for example an infeasible start).
    """
    nx, nu = B.shape
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", nu, N)
    gap = X[:, 1:] - ca.mtimes(ca.DM(A), X[:, :-1]) - ca.mtimes(ca.DM(B), U)
    Lq, Lr = ca.DM(np.linalg.cholesky(Q).T), ca.DM(np.linalg.cholesky(R).T)
    J = ca.sumsqr(ca.mtimes(Lq, X[:, :-1])) + ca.sumsqr(ca.mtimes(Lr, U))
    w = ca.vertcat(ca.vec(X), ca.vec(U))
    x0 = np.asarray(x0, dtype=float).reshape(nx)
    bound = np.array([np.broadcast_to(x1 if j <= N - Ntilde + 1 else x2, (nx,))
                      for j in range(N + 1)], dtype=float)
    lbx = np.concatenate([(-bound).ravel(), np.full(N * nu, -umax)])
    ubx = np.concatenate([bound.ravel(), np.full(N * nu, umax)])
    lbx[:nx] = ubx[:nx] = x0
    solver = ca.nlpsol("reference", "ipopt", {"x": w, "f": J, "g": ca.vec(gap)},
                       {"expand": True, "print_time": False,
                        "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12,
                                  "constr_viol_tol": 1e-12}})
    res = solver(x0=np.zeros(w.shape[0]), lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    if not solver.stats()["success"]:
        return None
    states = np.asarray(res["x"]).ravel()[: nx * (N + 1)].reshape(N + 1, nx)
    return float(res["f"]), states


def assert_in_schedule(states: np.ndarray, N: int, Ntilde: int, x1: np.ndarray,
                       x2: np.ndarray, tol: float = 1e-7) -> None:
    """Predicted states x_1..x_{N-Ntilde+1} in X1, the others in X2 (eq:cbf_constr, eq:ctr2)."""
    near = states[1 : N - Ntilde + 2]
    tail = states[N - Ntilde + 2 :]
    assert np.all(np.abs(near) <= x1 + tol), np.abs(near).max()
    assert np.all(np.abs(tail) <= x2 + tol), np.abs(tail).max() if tail.size else 0.0


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HCMPC_CACHE_DIR", str(tmp_path_factory.mktemp("hcmpc-cache")))
        yield


def test_reference_solve_gives_the_issue_value() -> None:
    got = reference(np.array([[1.5]]), np.eye(1), np.eye(1), 16 * np.eye(1), [5.0], 100, 4,
                    5.0, 15.0, 5.0)
    assert got is not None
    assert got[0] == pytest.approx(V_SCALAR, rel=1e-10)


@pytest.mark.parametrize("N", [50, 100, 200])
@pytest.mark.parametrize("backend", [None, "ipopt", "fatrop"])
def test_scalar_long_horizon(backend: str | None, N: int) -> None:
    mpc = HCMPC(scalar.problem(N, 4), backend=backend, options=NO_COMPILE.get(backend or "", {}))
    sol = mpc.solve(scalar.X0)
    assert sol.status is Status.OPTIMAL
    assert sol.value == pytest.approx(V_SCALAR, rel=1e-8)
    assert sol.states.shape == (N + 1, 1) and sol.states[0, 0] == 5.0
    assert_in_schedule(sol.states, N, 4, scalar.X1_BOUND, scalar.X2_BOUND)
    assert np.all(np.abs(sol.inputs) <= scalar.U_BOUND + 1e-9)
    # the value is the cost of the returned trajectory, which satisfies the dynamics
    x, u = sol.states[:, 0], sol.inputs[:, 0]
    np.testing.assert_allclose(x[1:], 1.5 * x[:-1] + u, atol=1e-8)
    assert sol.value == pytest.approx(float(np.sum(x[:-1] ** 2 + 16 * u**2)), rel=1e-12)


@pytest.mark.parametrize("backend", ["daqp-fast", "osqp", "ipopt-compiled"])
def test_other_backends_at_N_100(backend: str) -> None:
    sol = HCMPC(scalar.problem(100, 4), backend=backend,
                options=NO_COMPILE.get(backend, {})).solve(scalar.X0)
    assert sol.value == pytest.approx(V_SCALAR, rel=1e-8)
    assert_in_schedule(sol.states, 100, 4, scalar.X1_BOUND, scalar.X2_BOUND)


def test_default_backend_prestabilises_only_when_needed() -> None:
    short = condense(scalar.problem(11, 4).hc())
    assert short.gain is None and np.all(np.isfinite(short.lb))  # the paper's QPs unchanged
    long = condense(scalar.problem(100, 4).hc())
    assert long.gain is not None and not np.any(np.isfinite(long.ub))
    assert np.abs(np.linalg.eigvals(1.5 + long.gain)).max() < 1.0
    assert np.linalg.cond(long.H) < 1e3  # plain condensing: about 1.5^200
    # the double integrator stays plain (input bounds as simple bounds) up to N = 100
    assert condense(double_integrator.problem(100, 50).hc()).gain is None


def test_plain_condensing_at_long_horizons_is_never_called_optimal() -> None:
    for N in (30, 40, 60):
        sol = build_solver(scalar.problem(N, 4).hc(), "daqp", prestabilise=False).solve(
            scalar.X0, check=False)
        assert sol.status is not Status.OPTIMAL or sol.value == pytest.approx(V_SCALAR, rel=1e-8)
        assert sol.status is not Status.INFEASIBLE  # feasible: a numerical failure at worst
        assert sol.raw_status


@pytest.mark.parametrize("N", [20, 100])
def test_double_integrator_backends_agree(N: int) -> None:
    fam = double_integrator.problem(N, N // 2)
    ref = build_solver(fam.hc(), "ipopt").solve(double_integrator.X0)
    for backend in ("daqp", "daqp-fast"):
        sol = build_solver(fam.hc(), backend).solve(double_integrator.X0)
        assert sol.value == pytest.approx(ref.value, rel=1e-8)
        np.testing.assert_allclose(sol.states, ref.states, atol=1e-6)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    nx=st.sampled_from([1, 2]),
    rho=st.floats(1.0, 1.5),
    N=st.integers(20, 150),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_unstable_systems_match_an_independent_solve(nx: int, rho: float, N: int,
                                                            seed: int) -> None:
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(nx, nx))
    A = rho * M / max(abs(np.linalg.eigvals(M)))  # spectral radius exactly rho
    B = rng.normal(size=(nx, 1))
    Q = np.diag(rng.uniform(0.5, 2.0, nx))
    R = np.array([[rng.uniform(0.5, 20.0)]])
    x1 = rng.uniform(1.0, 3.0, nx)
    x2 = 3.0 * x1
    umax = float(rng.uniform(1.0, 5.0))
    x0 = rng.uniform(-0.6, 0.6, nx) * x1
    Ntilde = int(rng.integers(2, min(N, 10) + 1))
    ref = reference(A, B, Q, R, x0, N, Ntilde, x1, x2, umax)
    assume(ref is not None)  # infeasible (or unstabilisable within U) start
    fam = HCMPCProblem(LinearDynamics(A, B), QuadraticCost(Q, R), Box([-umax], [umax]),
                       Box(-x1, x1), Box(-x2, x2), N, Ntilde, check_inclusion=False)
    for backend in (None, "ipopt"):  # the default (QP) backend and the NLP path
        sol = HCMPC(fam, backend=backend).solve(x0, check=False)
        assert sol.status is Status.OPTIMAL, (backend, sol.status, sol.message)
        assert sol.value == pytest.approx(ref[0], rel=1e-7, abs=1e-9), backend
        assert_in_schedule(sol.states, N, Ntilde, x1, x2)


@settings(deadline=None)
@given(rho=st.floats(0.5, 1.6), N=st.integers(2, 60), r=st.floats(0.1, 50.0))
def test_condition_bound_bounds_the_plain_hessian(rho: float, N: int, r: float) -> None:
    fam = HCMPCProblem(LinearDynamics(np.array([[rho]]), np.eye(1)),
                       QuadraticCost(np.eye(1), np.array([[r]])), Box([-5.0], [5.0]),
                       Box([-5.0], [5.0]), Box([-15.0], [15.0]), N, 2, check_inclusion=False)
    bound = plain_condition_bound(np.array([[rho]]), np.eye(1), np.eye(1), np.array([[r]]), N)
    assume(bound < 1e12)  # beyond, a computed condition number is round-off
    qp = condense(fam.hc(), prestabilise=False)
    assert np.linalg.cond(qp.H) <= bound * (1 + 1e-9)


def test_explicit_solver_at_N_100() -> None:
    mpc = HCMPC(scalar.problem(100, 4))
    lo, hi = feasible_interval(mpc.solver.qp)
    assert (lo, hi) == pytest.approx((-20 / 3, 20 / 3), rel=1e-12)
    explicit = ExplicitSolver(mpc.solver, lo, hi)  # U binds near the ends
    assert explicit.breakpoints.size >= 2
    for x in np.linspace(lo, hi, 23):
        law = explicit.solve([x])
        qp = mpc.solve([x])
        assert law.status is Status.OPTIMAL and law.raw_status == "region law"
        assert law.value == pytest.approx(qp.value, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(law.states, qp.states, atol=1e-8)
