"""DAQP backend: dual active-set solver on the condensed QP.

The default for linear-quadratic problems. An active-set method ends on the
exact KKT point of its final working set, so value functions are exact up to
linear-algebra round-off, which certificates (differences and ratios of value
functions) need. On infeasibility a bisection of LPs over the stages names the
first predicted state that cannot be made feasible.
"""

from __future__ import annotations

import time

import numpy as np

from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.condensed import CondensedQP, condense, first_infeasible_stage

_STATUS = {
    1: Status.OPTIMAL,
    2: Status.OPTIMAL,  # soft-optimal: only with soft constraints, which we do not use
    -1: Status.INFEASIBLE,
    -2: Status.NUMERICAL_ERROR,  # cycling
    -3: Status.NUMERICAL_ERROR,  # unbounded (cannot happen with H > 0)
    -4: Status.MAX_ITERATIONS,
    -5: Status.NUMERICAL_ERROR,  # nonconvex
    -6: Status.NUMERICAL_ERROR,  # initial working set infeasible
}

DEFAULT_SETTINGS = {"primal_tol": 1e-12, "dual_tol": 1e-12, "iter_limit": 2000}


class DaqpSolver(BuiltSolver):
    """Condensed QP solved by DAQP, warm-started from the previous working set."""

    backend_name = "daqp"

    def __init__(self, problem: OptimalControlProblem, **settings) -> None:
        import daqp

        self._daqp = daqp
        self.problem = problem
        self.qp: CondensedQP = condense(problem)
        self._Q, self._R = problem.cost.Q, problem.cost.R  # type: ignore[attr-defined]
        unknown = set(settings) - {"primal_tol", "dual_tol", "iter_limit", "zero_tol", "pivot_tol"}
        if unknown:
            from hcmpc.exceptions import ConfigError

            raise ConfigError("solver.options", f"unknown DAQP settings {sorted(unknown)}")
        self.settings = {**DEFAULT_SETTINGS, **settings}
        qp = self.qp
        self._A = np.ascontiguousarray(qp.G) if qp.G.shape[0] else np.zeros((0, qp.n_var))
        self._n_rows = qp.G.shape[0]
        self._lower_general = np.full(self._n_rows, -1e30)
        self._sense = np.zeros(qp.n_var + self._n_rows, dtype=np.int32)
        self._ub_simple = np.where(np.isfinite(qp.ub), qp.ub, 1e30)
        self._lb_simple = np.where(np.isfinite(qp.lb), qp.lb, -1e30)
        self._bupper = np.empty(qp.n_var + self._n_rows)
        self._blower = np.concatenate([self._lb_simple, self._lower_general])
        self._bupper[: qp.n_var] = self._ub_simple
        self._bupper[qp.n_var :] = qp.w  # overwritten with w + S x0 at every solve

    def _call(self, f: np.ndarray, sense: np.ndarray) -> tuple[np.ndarray, int, dict]:
        """One DAQP solve with the current right-hand side (a fresh workspace each call)."""
        U, _, exitflag, info = self._daqp.solve(
            self.qp.H, f, self._A, self._bupper, self._blower, sense, **self.settings
        )
        return U, exitflag, info

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        qp = self.qp
        f = qp.F @ x0
        self._bupper[qp.n_var :] = qp.w + qp.S @ x0
        sense = self._sense
        if warm_start is not None and warm_start.active_set is not None:
            sense = np.where(warm_start.active_set, 1, 0).astype(np.int32)
        start = time.perf_counter()
        U, exitflag, info = self._call(f, sense)
        elapsed = time.perf_counter() - start
        status = Status.from_code(_STATUS, exitflag)
        iters = int(info.get("iterations", 0))
        lam = np.asarray(info.get("lam", np.zeros(0)))
        if status is not Status.OPTIMAL:
            message = f"DAQP exitflag {exitflag}"
            if status is Status.INFEASIBLE:
                message = self._diagnose(x0)
            return self.failed(x0, status, f"exitflag {exitflag}", elapsed, iters, message)
        U = np.asarray(U, dtype=float)
        inputs = U.reshape(qp.n_var // self.problem.nu, self.problem.nu)
        states, stage = qp.trajectory(x0, U, self._Q, self._R)
        return Solution(
            status=status,
            value=float(np.sum(stage)),
            inputs=inputs,
            states=states,
            stage_costs=stage,
            solve_time=elapsed,
            iterations=iters,
            raw_status=f"exitflag {exitflag}",
            problem=self.problem.name,
            x0=x0,
            active_set=lam != 0.0,
        )

    def _diagnose(self, x0: np.ndarray) -> str:
        """Locate the first predicted state that no admissible input can make feasible."""
        found = first_infeasible_stage(self.qp, x0)
        if found is None:
            return "DAQP reports infeasibility but an LP finds the constraints feasible (numerical)"
        stage, labels = found
        return (
            f"no input sequence in U keeps x_1..x_{stage} feasible; first infeasible "
            f"predicted state x_{stage} (constraint {', '.join(labels)})"
        )


class DaqpBackend(Backend):
    name = "daqp"
    install_hint = "pip install daqp"

    def supports(self, problem: OptimalControlProblem) -> str:
        if problem.is_linear_quadratic:
            return ""
        return "DAQP solves linear-quadratic problems only (linear dynamics, quadratic cost, affine sets); use 'ipopt'"

    def build(self, problem: OptimalControlProblem, **options) -> DaqpSolver:
        return DaqpSolver(problem, **options)
