"""Maximal control invariant sets (hcmpc.sets.invariant) against theory and independent checks.

The checks in this file do not use hcmpc's polyhedral code: vertices come from
solving every n-subset of facet rows, feasibility of inputs from scipy's
linprog directly, and control invariant boxes from one LP over the box
bounds and one input per box corner.
"""

from __future__ import annotations

import itertools

import numpy as np
from polytope_vertices import brute_vertices
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.models import LinearDynamics, NonlinearDynamics
from hcmpc.sets import Box, NormBound, Polytope
from hcmpc.sets.invariant import (
    InvariantPolytope,
    InvariantSetError,
    InvariantSetOptions,
    control_invariant_set,
)


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))


# -- independent checks (no hcmpc code) ----------------------------------------
def independent_invariance(A, B, H, h, Hu, hu, tol=1e-7) -> float:
    """Worst over the vertices of min_u max_i (H (A v + B u) - h)_i, by scipy's linprog."""
    nu = B.shape[1]
    worst = -np.inf
    for v in brute_vertices(H, h):
        c = np.r_[np.zeros(nu), 1.0]
        A_ub = np.block([[H @ B, -np.ones((H.shape[0], 1))], [Hu, np.zeros((Hu.shape[0], 1))]])
        b_ub = np.r_[h - H @ A @ v, hu]
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * nu + [(-10.0, None)])
        assert res.status == 0
        worst = max(worst, res.fun)
    return worst


def invariant_box(A, B, Hx, hx, Hu, hu, objective) -> tuple[np.ndarray, np.ndarray] | None:
    """A control invariant box [l, u] inside X maximising ``objective @ (l, u)``, by one LP.

    The corners are linear in (l, u), so "every corner has an input w in U with
    l <= A corner + B w <= u" is linear in (l, u, w_corner): an LP.
    """
    n, nu = B.shape
    corners = list(itertools.product((0, 1), repeat=n))
    nvar = 2 * n + len(corners) * nu
    rows, rhs = [], []

    def corner_map(sigma):  # corner = M @ (l, u)
        return np.hstack([np.diag(1 - np.array(sigma)), np.diag(np.array(sigma))])

    for k, sigma in enumerate(corners):
        M = corner_map(sigma)
        w = slice(2 * n + k * nu, 2 * n + (k + 1) * nu)
        for i in range(Hx.shape[0]):  # the corner lies in X
            row = np.zeros(nvar)
            row[: 2 * n] = Hx[i] @ M
            rows.append(row)
            rhs.append(hx[i])
        for i in range(Hu.shape[0]):  # w in U
            row = np.zeros(nvar)
            row[w] = Hu[i]
            rows.append(row)
            rhs.append(hu[i])
        for j in range(n):  # l_j <= (A corner + B w)_j <= u_j
            up = np.zeros(nvar)
            up[: 2 * n] = A[j] @ M
            up[n + j] -= 1.0
            up[w] = B[j]
            rows.append(up)
            rhs.append(0.0)
            lo = -up
            lo[n + j] += 1.0
            lo[j] -= 1.0
            rows.append(lo)
            rhs.append(0.0)
    for j in range(n):  # l <= u
        row = np.zeros(nvar)
        row[j], row[n + j] = 1.0, -1.0
        rows.append(row)
        rhs.append(0.0)
    c = np.zeros(nvar)
    c[: 2 * n] = -np.asarray(objective)
    res = linprog(c, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=(None, None))
    if res.status != 0:
        return None
    return res.x[:n], res.x[n: 2 * n]


def stays_in_X(A, B, Hx, hx, Hu, hu, x0, steps: int) -> bool:
    """Whether x0 is in X and inputs in U keep x_1..x_steps in X (one sparse LP).

    Every state of the maximal control invariant set passes; a state for which
    the LP is infeasible is outside it.
    """
    from scipy.sparse import block_diag, bmat, eye, kron

    n, nu = B.shape
    K = steps
    if np.any(Hx @ x0 > hx):
        return False
    # variables: x_1..x_K, u_0..u_{K-1};  x_{k+1} - A x_k - B u_k = 0,  x_1 - B u_0 = A x0
    shift = kron(eye(K, K, k=-1), -A)
    A_eq = bmat([[eye(n * K) + shift, kron(eye(K), -B)]], format="csr")
    b_eq = np.r_[A @ x0, np.zeros(n * (K - 1))]
    A_ub = block_diag([kron(eye(K), Hx), kron(eye(K), Hu)], format="csr")
    b_ub = np.r_[np.tile(hx, K), np.tile(hu, K)]
    res = linprog(np.zeros(A_eq.shape[1]), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=(None, None), method="highs")
    assert res.status in (0, 2), res.message
    return res.status == 0


def random_system(seed: int, n: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.8, 1.4) / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(n, nu))
    return A, B


def box_rows(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = half.size
    return np.vstack([np.eye(n), -np.eye(n)]), np.r_[half, half]


# -- scalar theory -------------------------------------------------------------
@given(a_abs=st.floats(1.05, 4.0), negative=st.booleans(), ubar=st.floats(0.05, 5.0),
       c=st.floats(0.1, 10.0))
def test_scalar_interval(a_abs: float, negative: bool, ubar: float, c: float) -> None:
    """|u| <= ubar, X = [-c, c], |a| > 1: C_inf = [-r, r], r = min(c, ubar/(|a|-1))."""
    a = -a_abs if negative else a_abs
    r = min(c, ubar / (a_abs - 1.0))
    result = control_invariant_set(LinearDynamics([[a]], [[1.0]]), Box([-c], [c]),
                                   Box([-ubar], [ubar]))
    upper = min(result.h[i] / result.H[i, 0] for i in range(2) if result.H[i, 0] > 0)
    lower = max(result.h[i] / result.H[i, 0] for i in range(2) if result.H[i, 0] < 0)
    assert upper == pytest.approx(r, rel=1e-7, abs=1e-9)
    assert lower == pytest.approx(-r, rel=1e-7, abs=1e-9)
    assert result.maximal and result.converged and result.verified
    assert result.volume == pytest.approx(2 * r, rel=1e-7)


def test_scalar_stable_keeps_X() -> None:
    result = control_invariant_set(LinearDynamics([[0.5]], [[1.0]]), Box([-3.0], [3.0]),
                                   Box([-0.1], [0.1]))
    assert result.iterations == 0 and result.method == "pre-set recursion"
    assert sorted(result.h.tolist()) == pytest.approx([3.0, 3.0])


# -- random 2-D and 3-D systems: invariance and maximality ---------------------------
def _check_random(seed: int, n: int, nu: int, options: InvariantSetOptions) -> None:
    A, B = random_system(seed, n, nu)
    half_x, half_u = np.ones(n), 0.5 * np.ones(nu)
    Hx, hx = box_rows(half_x)
    Hu, hu = box_rows(half_u)
    result = control_invariant_set(LinearDynamics(A, B), Box(-half_x, half_x),
                                   Box(-half_u, half_u), options)
    assert result.verified
    assert independent_invariance(A, B, result.H, result.h, Hu, hu) <= 1e-6
    verts = brute_vertices(result.H, result.h)
    assert np.all(Hx @ verts.T <= hx[:, None] + 1e-9)  # inside X
    assert result.n_vertices == verts.shape[0]
    if not result.maximal:
        assert not result.converged and result.gap > 0
        return
    # states a little beyond each facet leave X: the result is not too small
    for i in range(result.H.shape[0]):
        on_facet = verts[np.abs(result.H[i] @ verts.T - result.h[i]) <= 1e-7]
        assert on_facet.shape[0] >= n, f"row {i} is not a facet (redundant)"
        beyond = on_facet.mean(axis=0) + 1e-3 * result.H[i]
        assert not stays_in_X(A, B, Hx, hx, Hu, hu, beyond, steps=300), (i, beyond)
    objectives = [np.r_[-np.ones(n), np.ones(n)]]  # the widest box
    for j in range(n):
        for sign in (1.0, -1.0):  # boxes pushed towards each face of X
            obj = np.zeros(2 * n)
            obj[j if sign < 0 else n + j] = sign
            objectives.append(obj + 0.01 * np.r_[-np.ones(n), np.ones(n)])
    for obj in objectives:
        box = invariant_box(A, B, Hx, hx, Hu, hu, obj)
        assert box is not None  # the origin is an invariant box
        lo, up = box
        for corner in itertools.product(*zip(lo, up, strict=True)):
            assert np.all(result.H @ np.array(corner) <= result.h + 1e-6), (obj, corner)


@settings(max_examples=12)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_2d(seed: int) -> None:
    _check_random(seed, 2, 1, InvariantSetOptions(max_iterations=60, max_facets=60))


@settings(max_examples=4)
@given(seed=st.integers(0, 2**31 - 1), nu=st.sampled_from([1, 2]))
def test_random_3d(seed: int, nu: int) -> None:
    _check_random(seed, 3, nu, InvariantSetOptions(max_iterations=40, max_facets=60,
                                                   inner_iterations=10))


@pytest.mark.parametrize("seed", [2, 15, 24, 26])
def test_fixed_2d_seeds_are_maximal(seed: int) -> None:
    """Seeds that converge only in the limit (extrapolated) or after several iterations."""
    A, B = random_system(seed, 2, 1)
    result = control_invariant_set(LinearDynamics(A, B), Box(-np.ones(2), np.ones(2)),
                                   Box([-0.5], [0.5]))
    assert result.maximal
    _check_random(seed, 2, 1, InvariantSetOptions())


def test_double_integrator_converges_finitely() -> None:
    A = np.array([[1.0, 0.2], [0.0, 1.0]])
    B = np.array([[0.02], [0.2]])
    result = control_invariant_set(LinearDynamics(A, B), Box([-1.0, -2.0], [1.0, 2.0]),
                                   Box([-2.0], [2.0]))
    assert result.method == "pre-set recursion" and result.maximal and result.iterations > 0
    # braking from (p, v) = (1 - v^2/(2 a_max), v) is possible: the corner (1, 2) is cut off
    assert np.any(result.H @ np.array([1.0, 2.0]) > result.h + 0.1)
    assert independent_invariance(A, B, result.H, result.h, *box_rows(np.array([2.0]))) <= 1e-7


# -- budgets: inner approximations are invariant, never an unverified set ------------
def test_iteration_budget_gives_inner_invariant_set() -> None:
    A, B = random_system(2, 2, 1)  # its limit is found after 10 iterations
    Hu, hu = box_rows(np.array([0.5]))
    full = control_invariant_set(LinearDynamics(A, B), Box(-np.ones(2), np.ones(2)),
                                 Box([-0.5], [0.5]))
    cut = control_invariant_set(LinearDynamics(A, B), Box(-np.ones(2), np.ones(2)),
                                Box([-0.5], [0.5]), InvariantSetOptions(max_iterations=3))
    assert not cut.converged and not cut.maximal and cut.gap > 0
    assert cut.method == "inner recursion" and cut.iterations == 3
    assert independent_invariance(A, B, cut.H, cut.h, Hu, hu) <= 1e-6
    # the inner set lies inside the maximal one
    for v in brute_vertices(cut.H, cut.h):
        assert np.all(full.H @ v <= full.h + 1e-6)
    assert 0 < cut.volume <= full.volume + 1e-9


def test_no_budget_left_raises() -> None:
    A, B = random_system(2, 2, 1)
    with pytest.raises(InvariantSetError, match="did not converge"):
        control_invariant_set(LinearDynamics(A, B), Box(-np.ones(2), np.ones(2)),
                              Box([-0.5], [0.5]),
                              InvariantSetOptions(max_iterations=2, inner_iterations=0))


def test_empty_maximal_set_raises() -> None:
    # x+ = 2 x, u = 0 only: from X = [1, 2] every state leaves X
    with pytest.raises(InvariantSetError, match="no control invariant set"):
        control_invariant_set(LinearDynamics([[2.0]], [[1.0]]), Box([1.0], [2.0]),
                              Box([0.0], [0.0]))


# -- errors ----------------------------------------------------------------------
def test_nonlinear_dynamics_out_of_scope() -> None:
    dyn = NonlinearDynamics(lambda x, u: x + u, 1, 1)
    with pytest.raises(ConfigError, match="out of scope") as info:
        control_invariant_set(dyn, Box([-1.0], [1.0]), Box([-1.0], [1.0]))
    assert info.value.field == "model"


@pytest.mark.parametrize("X, field, match", [
    (Box([-1.0, -np.inf], [1.0, 1.0]), "within", "unbounded"),
    (NormBound(np.eye(2), 1.0), "within", "polyhedral"),
    (Box([-1.0], [1.0]), "within", "2 dimensions"),
])
def test_bad_candidate_sets(X, field: str, match: str) -> None:
    dyn = LinearDynamics(np.eye(2), np.ones((2, 1)))
    with pytest.raises(ConfigError, match=match) as info:
        control_invariant_set(dyn, X, Box([-1.0], [1.0]))
    assert info.value.field == field


def test_huge_numbers_are_a_clear_error() -> None:
    with pytest.raises(InvariantSetError, match="numerical range"):
        control_invariant_set(LinearDynamics([[1e308]], [[1.0]]), Box([-5.0], [5.0]),
                              Box([-1.0], [1.0]))


@pytest.mark.parametrize("kwargs, field", [
    ({"max_iterations": 0}, "max_iterations"),
    ({"max_facets": 2.5}, "max_facets"),
    ({"tol": True}, "tol"),
    ({"tol": 0.5}, "tol"),
    ({"inner_iterations": -1}, "inner_iterations"),
])
def test_options_validated(kwargs, field: str) -> None:
    with pytest.raises(ConfigError) as info:
        InvariantSetOptions(**kwargs)
    assert info.value.field == field


def test_options_from_mapping_names_the_path() -> None:
    with pytest.raises(ConfigError, match="unknown option") as info:
        InvariantSetOptions.from_mapping({"max_iter": 3}, "sets.X1")
    assert info.value.field == "sets.X1.max_iter"
    with pytest.raises(TypeError):
        InvariantSetOptions(5)  # type: ignore[misc]  # keyword-only


# -- result object, TOML and cache ------------------------------------------------
def test_result_round_trips_through_toml() -> None:
    import tomllib

    A = np.array([[1.0, 0.2], [0.0, 1.0]])
    B = np.array([[0.02], [0.2]])
    result = control_invariant_set(LinearDynamics(A, B), Box([-1.0, -2.0], [1.0, 2.0]),
                                   Box([-2.0], [2.0]))
    table = tomllib.loads(result.to_toml("X1"))["sets"]["X1"]
    assert table["kind"] == "polytope"
    np.testing.assert_array_equal(np.array(table["H"]), result.H + 0.0)
    np.testing.assert_array_equal(np.array(table["h"]), result.h)
    assert set(result.to_dict()) >= {"H", "h", "iterations", "converged", "maximal", "n_facets"}
    P = result.polytope("X1")
    assert isinstance(P, InvariantPolytope) and isinstance(P, Polytope) and P.result is result
    with pytest.raises(ConfigError):
        InvariantPolytope(result.H, result.h, name="X1")


def test_cache_hit_is_verified_again(tmp_path, monkeypatch) -> None:
    import json

    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "c"))
    dyn = LinearDynamics([[1.5]], [[1.0]])
    args = (dyn, Box([-5.0], [5.0]), Box([-1.0], [1.0]))
    first = control_invariant_set(*args, cache=True)
    second = control_invariant_set(*args, cache=True)
    assert not first.from_cache and second.from_cache
    np.testing.assert_allclose(second.h, first.h)
    # plant a set that is not invariant (with a valid checksum): it must be recomputed
    from hcmpc.cache import _digest

    entry = next((tmp_path / "c" / "invariant-sets").glob("*.json"))
    record = json.loads(entry.read_text())
    record["payload"]["h"] = [4.0, 4.0]
    record["sha256"] = _digest(record["payload"])
    entry.write_text(json.dumps(record))
    third = control_invariant_set(*args, cache=True)
    assert not third.from_cache
    np.testing.assert_allclose(np.sort(third.h), [2.0, 2.0])


def test_unusable_cache_warns_and_computes(tmp_path, monkeypatch, caplog) -> None:
    root = tmp_path / "shared"
    root.mkdir()
    root.chmod(0o777)
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(root))
    with caplog.at_level("WARNING", logger="hcmpc.sets.invariant"):
        result = control_invariant_set(LinearDynamics([[1.5]], [[1.0]]), Box([-5.0], [5.0]),
                                       Box([-1.0], [1.0]), cache=True)
    assert result.maximal
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "without the cache" in warnings[0].getMessage()


def test_errors_are_hcmpc_errors() -> None:
    assert issubclass(InvariantSetError, HCMPCError)


# -- progress (issue 21, item 5) -------------------------------------------------------
def test_progress_follows_the_recursion_and_changes_nothing(capsys) -> None:
    A, B = random_system(2, 2, 1)  # its limit is found after 10 iterations
    args = (LinearDynamics(A, B), Box(-np.ones(2), np.ones(2)), Box([-0.5], [0.5]))
    seen: list[tuple[str, float]] = []
    followed = control_invariant_set(*args, progress=lambda m, f: seen.append((m, f)))
    plain = control_invariant_set(*args)
    assert np.array_equal(followed.H, plain.H) and np.array_equal(followed.h, plain.h)
    assert len(seen) >= 2 and seen[0][0].startswith("iteration 1: ")
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions) and 0.0 < fractions[-1] <= 1.0
    shown = control_invariant_set(*args, progress=True)  # a rich bar on stderr, then gone
    assert np.array_equal(shown.H, plain.H)
    with pytest.raises(ConfigError, match=r"^progress: "):
        control_invariant_set(*args, progress="yes")
