"""``daqp-fast``: the DAQP backend with a reused workspace and a vectorised rollout.

Same condensed QP and the same solutions as ``daqp`` (:mod:`hcmpc.solvers.daqp_`),
built for repeated closed-loop solves:

* one ``daqp.Model`` workspace, set up once; each solve only updates the
  linear term ``F x0`` and the right-hand side ``w + S x0``;
* the warm start's active set (if any) is passed as the initial working set,
  otherwise the solve starts cold, so a result never depends on call history;
* states and stage costs from the condensed prediction matrices
  (``x = Phi x0 + Gamma U``) in two matrix products instead of ``N`` model and
  cost calls, which is what dominated ``daqp`` (about 130 of 143 µs per solve
  for the double integrator at N = 20).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.models.costs import QuadraticCost
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.condensed import CondensedQP, condense, first_infeasible_stage
from hcmpc.solvers.daqp_ import _STATUS, DEFAULT_SETTINGS

_KNOWN = {"primal_tol", "dual_tol", "iter_limit", "zero_tol", "pivot_tol"}


class DaqpFastSolver(BuiltSolver):
    """Condensed QP in one persistent DAQP workspace."""

    backend_name = "daqp-fast"

    def __init__(self, problem: OptimalControlProblem, **settings: Any) -> None:
        import daqp

        unknown = sorted(set(settings) - _KNOWN)
        if unknown:
            raise ConfigError("solver.options",
                              f"unknown DAQP settings {unknown}; known: {sorted(_KNOWN)}")
        self.problem = problem
        qp: CondensedQP = condense(problem)
        self.qp = qp
        n, m = qp.n_var, qp.G.shape[0]
        self._n = n
        A = np.ascontiguousarray(qp.G) if m else np.zeros((0, n))
        self._lb = np.concatenate([np.where(np.isfinite(qp.lb), qp.lb, -1e30),
                                   np.full(m, -1e30)])
        self._ub = np.concatenate([np.where(np.isfinite(qp.ub), qp.ub, 1e30), qp.w])
        self._f = np.zeros(n)
        self._cold = np.zeros(n + m, dtype=np.int32)
        self._sense = np.zeros(n + m, dtype=np.int32)
        self._model = daqp.Model()
        flag, _ = self._model.setup(np.ascontiguousarray(qp.H), self._f, A, self._ub, self._lb,
                                    self._cold)
        if flag < 0:
            raise ConfigError("solver.backend", f"DAQP could not set up the QP of {problem.name} "
                              f"(exitflag {flag}); the Hessian must be positive definite")
        self._model.settings = {**DEFAULT_SETTINGS, **settings}
        # prediction x_j = Phi_j x0 + Gamma_j U, stacked over j = 0..N
        N, nx = problem.N, problem.nx
        self._Phi = qp.Phi.reshape((N + 1) * nx, nx)
        self._Gamma = qp.Gamma.reshape((N + 1) * nx, n)
        cost = problem.cost
        if not isinstance(cost, QuadraticCost):  # condense() has checked this already
            raise ConfigError("cost", "daqp-fast needs a QuadraticCost")
        self._Q, self._R = cost.Q, cost.R

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        qp = self.qp
        n = self._n
        np.matmul(qp.F, x0, out=self._f)
        self._ub[n:] = qp.w + qp.S @ x0
        sense = self._cold
        if warm_start is not None and warm_start.active_set is not None \
                and warm_start.active_set.size == sense.size:
            sense = self._sense
            np.copyto(sense, warm_start.active_set, casting="unsafe")
        start = time.perf_counter()
        self._model.update(f=self._f, bupper=self._ub, sense=sense)
        U, _, exitflag, info = self._model.solve()
        elapsed = time.perf_counter() - start
        status = _STATUS.get(int(exitflag), Status.SOLVER_ERROR)
        iters = int(info.get("iterations", 0))
        if status is not Status.OPTIMAL:
            message = f"DAQP exitflag {exitflag}"
            if status is Status.INFEASIBLE:
                found = first_infeasible_stage(qp, x0)
                if found is not None:
                    stage, labels = found
                    message = (f"no input sequence in U keeps x_1..x_{stage} feasible; first "
                               f"infeasible predicted state x_{stage} "
                               f"(constraint {', '.join(labels)})")
            return self.failed(x0, status, f"exitflag {exitflag}", elapsed, iters, message)
        U = np.array(U, dtype=float)
        N, nx, nu = self.problem.N, self.problem.nx, self.problem.nu
        states = (self._Phi @ x0 + self._Gamma @ U).reshape(N + 1, nx)
        inputs = U.reshape(N, nu)
        X = states[:N]
        stage = np.einsum("ij,jk,ik->i", X, self._Q, X) + np.einsum("ij,jk,ik->i", inputs,
                                                                      self._R, inputs)
        lam = np.asarray(info.get("lam", np.zeros(0)))
        return Solution(
            status=status, value=float(stage.sum()), inputs=inputs, states=states,
            stage_costs=stage, solve_time=elapsed, iterations=iters,
            raw_status=f"exitflag {exitflag}", problem=self.problem.name, x0=x0,
            active_set=lam != 0.0,
        )


class DaqpFastBackend(Backend):
    name = "daqp-fast"
    install_hint = "pip install daqp"

    def supports(self, problem: OptimalControlProblem) -> str:
        if problem.is_linear_quadratic:
            return ""
        return ("DAQP solves linear-quadratic problems only (linear dynamics, quadratic cost, "
                "affine sets); use 'fatrop' or 'ipopt'")

    def build(self, problem: OptimalControlProblem, **options: Any) -> DaqpFastSolver:
        return DaqpFastSolver(problem, **options)
