"""Issue 20, item 8: a converged value is checked by what it means, not only by residuals.

An unstable, saturated 1-D system (``x+ = 2x + u``, ``|u| <= 1``, ``X1 = [-1, 1]``, the
maximal control invariant set) at N = 60 and 150: near the edge of ``X1`` a trajectory
whose dynamics residuals pass the 1e-8 relative check drifts off the edge, and fatrop's
value was wrong by 1.6e-6 (x0 = 0.999) to 7.7e-4 (x0 = 1 - 1e-6), IPOPT's by 1.6e-8 to
7.8e-6, all marked optimal. The reference is an independent sparse QP (qpOASES on the
multiple-shooting form); at x0 = 1 every feasible input sequence holds x_j = 1 on X1's
stretch, so V >= 2 (N - Ntilde + 1).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hcmpc import Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc.solution import Status
from hcmpc.solvers import build_solver
from hcmpc.solvers.verify import findings, trajectory_check

NTILDE = 3
#: OSQP (first-order) reaches its iteration limit near the edge, slowly; it is left out
BACKENDS = ("fatrop", "ipopt", "sqp", "daqp", "daqp-fast")


def _problem(N: int):
    return HCMPCProblem(LinearDynamics([[2.0]], [[1.0]]), QuadraticCost([[1.0]], [[1.0]]),
                        Box([-1.0], [1.0]), Box([-1.0], [1.0]), Box([-3.0], [3.0]),
                        N, NTILDE).hc()


def _reference(N: int, x0: float) -> float:
    """``V`` by qpOASES on ``z = (x_0..x_N, u_0..u_{N-1})`` (nothing of hcmpc's transcription)."""
    nz = 2 * N + 1
    H = np.diag([2.0] * N + [0.0] + [2.0] * N)  # x_N carries no cost (stages 0..N-1)
    A = np.zeros((N, nz))
    for j in range(N):  # x_{j+1} - 2 x_j - u_j = 0
        A[j, j + 1], A[j, j], A[j, N + 1 + j] = 1.0, -2.0, -1.0
    lbx = np.concatenate([[x0], [-1.0] * (N - NTILDE + 1), [-3.0] * (NTILDE - 1), [-1.0] * N])
    ubx = -lbx
    ubx[0] = x0
    qp = ca.conic("ref", "qpoases", {"h": ca.DM(H).sparsity(), "a": ca.DM(A).sparsity()},
                  {"printLevel": "none", "terminationTolerance": 1e-13})
    res = qp(h=ca.DM(H), g=ca.DM.zeros(nz), a=ca.DM(A), lba=0.0, uba=0.0, lbx=lbx, ubx=ubx)
    z = np.asarray(res["x"]).reshape(-1)
    x, u = z[: N + 1], z[N + 1:]
    return float(np.sum(x[:N] ** 2) + np.sum(u ** 2))


@pytest.mark.parametrize("N, x0", [(60, 0.9), (60, 0.999), (60, 1 - 1e-6), (150, 0.999)])
def test_converged_values_match_an_independent_solve(N: int, x0: float) -> None:
    problem = _problem(N)
    ref = _reference(N, x0)
    check = trajectory_check(problem)
    for name in BACKENDS:
        sol = build_solver(problem, name).solve([x0], check=False)
        if not sol.success:
            continue  # a failure is reported as one; only what is called optimal must be right
        gap = abs(sol.value - ref) / max(1.0, abs(ref))
        assert gap <= 1e-8, (name, sol.value, ref, sol.message)
        report = check(np.array([x0]), sol.states, sol.inputs)
        assert not findings(report, sol.value, build_solver(problem, "daqp").tolerances), name


@pytest.mark.parametrize("N", [60, 150])
def test_a_value_below_what_is_feasible_is_not_optimal(N: int) -> None:
    floor = 2.0 * (N - NTILDE + 1)  # x_j = 1, u_j = -1 while X1 holds
    for name in ("fatrop", "ipopt", "sqp"):
        sol = build_solver(_problem(N), name).solve([1.0 - 1e-12], check=False)
        if sol.success:
            assert sol.value >= floor * (1 - 1e-8), (name, sol.value, floor)
        else:
            assert sol.status is not Status.OPTIMAL


def test_polished_solution_says_so() -> None:
    sol = build_solver(_problem(60), "fatrop").solve([0.999], check=False)
    assert sol.success
    ref = _reference(60, 0.999)
    assert abs(sol.value - ref) <= 1e-8 * ref
    if "polished" in sol.message:  # fatrop's own value is off by ~1.6e-6 here
        assert "fatrop returned V = " in sol.message and "relative" in sol.message


# ----------------------------------------------------------------- issue 30, item 6
def _just_outside_invariant_x1():
    """The shipped double-integrator axis with X1 the maximal control invariant set, and
    states 5e-9 .. 5e-8 outside each facet of X1 (zero margin: DAQP's point is barely
    infeasible, and the value check's own DAQP solver re-entered the check until a
    RecursionError)."""
    from pathlib import Path

    from scipy.optimize import linprog

    from hcmpc.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[2] / "examples"
                      / "double_integrator_invariant.toml")
    H, h = cfg.problem.X1.H, cfg.problem.X1.h
    states = []
    for i in range(H.shape[0]):
        on = linprog(-H[i], A_ub=H, b_ub=h, bounds=[(None, None)] * H.shape[1]).x
        states += [on + eps * H[i] / np.linalg.norm(H[i]) for eps in (5e-9, 1e-8, 2e-8, 5e-8)]
    return cfg, states


@pytest.mark.parametrize("backend", ["daqp", "daqp-fast", "osqp"])
def test_the_value_check_never_reenters_itself(backend: str) -> None:
    from hcmpc import HCMPC, simulate
    from hcmpc.solvers.value_check import reference_solver

    cfg, states = _just_outside_invariant_x1()
    solver = build_solver(cfg.ocp, backend)
    for x0 in states:
        sol = solver.solve(x0, check=False)  # was: RecursionError
        assert sol.success or sol.status in (Status.INACCURATE, Status.INFEASIBLE,
                                             Status.NUMERICAL_ERROR), sol.status
    ref = reference_solver(solver)
    assert ref.is_reference and "_value_daqp" not in ref.__dict__  # it never checks values
    run = simulate(HCMPC(cfg.problem, backend), states[-1], 5)
    assert run.status in ("completed", "infeasible", "inaccurate", "numerical_error"), run.status
