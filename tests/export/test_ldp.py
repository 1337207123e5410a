"""The C solver ``hcmpc_ldp.c`` alone: optimal points equal DAQP's, infeasibility is proven.

The solver is compiled on its own and called through ``ctypes`` on least-distance
problems ``min 0.5 |z|^2 s.t. M z <= d`` with random, duplicated and linearly
dependent rows, and on infeasible ones (where a dependent violated row has an
unbounded dual ray).
"""

from __future__ import annotations

import ctypes
import subprocess
from importlib import resources

import numpy as np
import pytest

from hcmpc.compilation import find_compiler
from hcmpc.export.csource import CFLAGS
from hcmpc.export.status import LDP_STATUS
from hcmpc.solution import Status

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
_D = ctypes.POINTER(ctypes.c_double)


class _Problem(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("m", ctypes.c_int), ("M", _D), ("max_iter", ctypes.c_int),
                ("primal_tol", ctypes.c_double), ("dual_tol", ctypes.c_double),
                ("dep_tol", ctypes.c_double)]


class _Work(ctypes.Structure):
    _fields_ = [("work_set", ctypes.POINTER(ctypes.c_int)), ("in_set", ctypes.c_char_p),
                *[(name, _D) for name in ("lam", "lam_star", "chol", "gram", "tmp", "tmp2")]]


@pytest.fixture(scope="module")
def ldp(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ldp")
    src = resources.files("hcmpc.export").joinpath("c")
    for name in ("hcmpc_ldp.c", "hcmpc_ldp.h"):
        (folder / name).write_text(src.joinpath(name).read_text())
    lib = folder / "libldp.so"
    subprocess.run([find_compiler(), *CFLAGS, "-shared", "-o", str(lib),
                    str(folder / "hcmpc_ldp.c"), "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


def solve(lib, M: np.ndarray, d: np.ndarray) -> tuple[Status, np.ndarray, int]:
    m, n = M.shape
    M = np.ascontiguousarray(M, dtype=float)
    d = np.ascontiguousarray(d, dtype=float)
    bufs = {name: np.zeros(n * n if name in ("chol", "gram") else n)
            for name in ("lam", "lam_star", "chol", "gram", "tmp", "tmp2")}
    work_set = (ctypes.c_int * n)()
    in_set = ctypes.create_string_buffer(m)
    work = _Work(work_set, ctypes.cast(in_set, ctypes.c_char_p),
                 *[bufs[k].ctypes.data_as(_D) for k in ("lam", "lam_star", "chol", "gram",
                                                        "tmp", "tmp2")])
    problem = _Problem(n, m, M.ctypes.data_as(_D), 2000, 1e-11, 1e-13, 1e-12)
    z = np.zeros(n)
    iters = ctypes.c_int(0)
    code = lib.hcmpc_ldp_solve(ctypes.byref(problem), d.ctypes.data_as(_D), z.ctypes.data_as(_D),
                               ctypes.byref(work), ctypes.byref(iters))
    return LDP_STATUS[code], z, iters.value


def reference(M: np.ndarray, d: np.ndarray) -> np.ndarray:
    import daqp

    n = M.shape[1]
    z, _, flag, _ = daqp.solve(np.eye(n), np.zeros(n), np.ascontiguousarray(M), d,
                               np.full(d.size, -1e30), np.zeros(d.size, dtype=np.int32))
    assert flag == 1
    return np.asarray(z)


def _unit(rows: np.ndarray) -> np.ndarray:
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", range(12))
def test_random_feasible_problems_match_daqp(ldp, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    M = _unit(rng.normal(size=(3 * n, n)))
    z0 = rng.normal(size=n) * 3
    d = M @ z0 + rng.uniform(0, 1, 3 * n) * (rng.uniform(size=3 * n) < 0.5)
    status, z, _ = solve(ldp, M, d)
    assert status is Status.OPTIMAL
    np.testing.assert_allclose(z, reference(M, d), atol=1e-9)
    assert np.all(M @ z <= d + 1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_duplicated_and_dependent_rows(ldp, seed):
    rng = np.random.default_rng(100 + seed)
    n = 4
    base = _unit(rng.normal(size=(5, n)))
    combo = _unit(base[:2].sum(axis=0, keepdims=True))  # dependent on two rows
    M = np.vstack([base, base[:3], combo])
    z0 = -3.0 * rng.normal(size=n)
    d = M @ z0  # every row active at z0: degenerate
    status, z, _ = solve(ldp, M, d)
    assert status is Status.OPTIMAL
    np.testing.assert_allclose(z, reference(M, d), atol=1e-8)


def test_opposite_rows_are_infeasible(ldp):
    M = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    status, _, _ = solve(ldp, M, np.array([-1.0, -1.0, 5.0]))  # z1 <= -1 and z1 >= 1
    assert status is Status.INFEASIBLE


@pytest.mark.parametrize("seed", range(6))
def test_random_infeasible_problems(ldp, seed):
    """Rows of a simplex's normals with negative offsets: sum of t_i m_i = 0, t > 0."""
    rng = np.random.default_rng(200 + seed)
    n = 3
    normals = _unit(rng.normal(size=(n, n)))
    last = -normals.sum(axis=0)
    M = _unit(np.vstack([normals, last, rng.normal(size=(4, n))]))
    d = np.concatenate([-rng.uniform(0.1, 1.0, n + 1), rng.uniform(1, 2, 4)])
    # positive combination of the first n+1 rows is zero, with a negative combination of d
    status, _, _ = solve(ldp, M, d)
    assert status is Status.INFEASIBLE


def test_unconstrained_minimum_needs_no_iteration(ldp):
    M = _unit(np.array([[1.0, 1.0], [1.0, -1.0]]))
    status, z, iterations = solve(ldp, M, np.array([1.0, 2.0]))
    assert status is Status.OPTIMAL and iterations == 0 and np.all(z == 0.0)
