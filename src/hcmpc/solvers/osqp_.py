"""OSQP backend on the condensed QP, for cross-checking the DAQP path.

OSQP is a first-order method; with 1e-10 tolerances its optimal values agree
with DAQP to about 1e-8 relative.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from hcmpc.exceptions import ConfigError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.condensed import condense

DEFAULT_SETTINGS = {
    "eps_abs": 1e-10,
    "eps_rel": 1e-10,
    "max_iter": 200000,
    "polishing": False,  # OSQP prints to stdout when polishing; tolerances suffice
    "verbose": False,
}


def map_status(text: str) -> Status:
    """Map OSQP's status text to :class:`Status` (unknown: solver error)."""
    text = text.lower()
    if text == "solved":
        return Status.OPTIMAL
    if "infeasible" in text and "dual" not in text:
        return Status.INFEASIBLE
    if "maximum iterations" in text or "time limit" in text:
        return Status.MAX_ITERATIONS
    if "inaccurate" in text or "non convex" in text or "unsolved" in text:
        return Status.NUMERICAL_ERROR
    return Status.SOLVER_ERROR


class OsqpSolver(BuiltSolver):
    backend_name = "osqp"
    uses_initial_guess = True

    def __init__(self, problem: OptimalControlProblem, **settings) -> None:
        import osqp

        self.problem = problem
        self.qp = qp = condense(problem)
        opts = {**DEFAULT_SETTINGS, **settings}
        if "polish" in opts:  # older OSQP name
            opts["polishing"] = opts.pop("polish")
        self._A = sp.csc_matrix(np.vstack([np.eye(qp.n_var), qp.G]))
        self._l = np.concatenate([qp.lb, np.full(qp.G.shape[0], -np.inf)])
        self._u = np.concatenate([qp.ub, np.zeros(qp.G.shape[0])])
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(
                P=sp.csc_matrix(np.triu(qp.H)), q=np.zeros(qp.n_var), A=self._A, l=self._l,
                u=self._u, **opts,
            )
        except (TypeError, ValueError) as err:
            opts["polish"] = opts.pop("polishing")
            try:
                self._solver = osqp.OSQP()
                self._solver.setup(
                    P=sp.csc_matrix(np.triu(qp.H)), q=np.zeros(qp.n_var), A=self._A, l=self._l,
                    u=self._u, **opts,
                )
            except (TypeError, ValueError) as err2:
                raise ConfigError("solver.options", f"OSQP rejected the settings: {err2}") from err

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        qp = self.qp
        self._u[qp.n_var :] = qp.w + qp.S @ x0
        self._solver.update(q=qp.F @ x0, u=self._u)
        if warm_start is not None and warm_start.success:
            self._solver.warm_start(x=warm_start.inputs.reshape(-1))
        start = time.perf_counter()
        try:
            res = self._solver.solve(raise_error=False)
        except TypeError:  # OSQP < 1.0 has no raise_error
            res = self._solver.solve()
        elapsed = time.perf_counter() - start
        status = map_status(str(res.info.status))
        iters = int(res.info.iter)
        if status is not Status.OPTIMAL:
            return self.failed(x0, status, str(res.info.status), elapsed, iters, str(res.info.status))
        U = np.asarray(res.x, dtype=float)
        inputs = U.reshape(-1, self.problem.nu)
        states, stage = self.rollout(x0, inputs)
        return Solution(
            status=status, value=float(np.sum(stage)), inputs=inputs, states=states,
            stage_costs=stage, solve_time=elapsed, iterations=iters,
            raw_status=str(res.info.status), problem=self.problem.name, x0=x0,
        )


class OsqpBackend(Backend):
    name = "osqp"
    install_hint = 'pip install "hcmpc[osqp]"'

    def supports(self, problem: OptimalControlProblem) -> str:
        return "" if problem.is_linear_quadratic else "OSQP solves linear-quadratic problems only"

    def build(self, problem: OptimalControlProblem, **options) -> OsqpSolver:
        return OsqpSolver(problem, **options)
