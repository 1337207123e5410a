"""The condensed QP of a soft problem, with slack variables, and its DAQP and OSQP solvers.

With the condensed QP of :func:`~hcmpc.transcription.condensed.condense` (all
rows, soft ones included) and one slack per softened row (a row of a soft
segment on a predicted state), the soft QP is

.. math::

    \\min_{v, s}\\ \\tfrac12 v^\\top H v + x_0^\\top F^\\top v
        + \\sum_i \\rho_i \\big(s_i + \\tfrac{c}{2} s_i^2\\big)
    \\quad\\text{s.t.}\\quad lb \\le v \\le ub,\\; G v - E s \\le w + S x_0,\\; s \\ge 0,

``E`` selecting the softened rows (:mod:`hcmpc.sets.soft`). Its Hessian is
positive definite, so DAQP solves it as it solves the hard one. The predicted
states and inputs come from the prediction maps of ``v``; the multipliers of the
softened rows give :attr:`~hcmpc.solution.Solution.soft_dual_max`, which the
check (:mod:`hcmpc.solvers.soft`) compares with the penalties.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.interrupts import INTERRUPTIBLE_SIZE, interruptible
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.soft import SLACK_CURVATURE
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import BuiltSolver
from hcmpc.solvers.verify import CheckTolerances
from hcmpc.transcription.condensed import CondensedQP, condense

_INF = 1e30  # DAQP's infinity
#: OSQP's settings on a soft QP beyond the hard one's: the penalties make the dual scale large
#: (1e4), so ADMM alone ends "solved inaccurate" from some warm starts; polishing (an
#: active-set refinement) returns the exact KKT point the hard problem's solvers return
SOFT_OSQP_SETTINGS = {"polishing": True}


@dataclass(frozen=True)
class SoftQP:
    """The augmented QP data in ``z = (v, s)`` (see the module docstring).

    Attributes
    ----------
    qp : CondensedQP
        The hard condensed QP (all rows).
    soft_rows : ndarray of int
        Rows of ``qp.G`` that carry a slack, in slack order.
    penalties : ndarray
        ``rho_i`` of each slack.
    H, G, lb, ub : ndarray
        Hessian, rows and simple bounds of ``z``.
    """

    qp: CondensedQP
    soft_rows: np.ndarray
    penalties: np.ndarray
    H: np.ndarray
    G: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    @classmethod
    def of(cls, problem: OptimalControlProblem, prestabilise: bool | None = None) -> SoftQP:
        """The soft QP of ``problem`` (its soft segments' rows relaxed)."""
        qp = condense(problem, prestabilise)
        by_stage = problem.schedule.penalties()  # x_1 .. x_N
        weights = np.array([np.nan if r.label == "U" or by_stage[r.stage - 1] is None
                            else by_stage[r.stage - 1] for r in qp.rows], dtype=float)
        soft = np.flatnonzero(np.isfinite(weights))
        n, ms = qp.n_var, soft.size
        rho = weights[soft]
        H = np.zeros((n + ms, n + ms))
        H[:n, :n] = qp.H
        H[n:, n:] = np.diag(SLACK_CURVATURE * rho)
        E = np.zeros((qp.G.shape[0], ms))
        E[soft, np.arange(ms)] = 1.0
        return cls(qp=qp, soft_rows=soft, penalties=rho, H=H, G=np.hstack([qp.G, -E]),
                   lb=np.concatenate([qp.lb, np.zeros(ms)]),
                   ub=np.concatenate([qp.ub, np.full(ms, np.inf)]))

    @property
    def n_var(self) -> int:
        return int(self.H.shape[0])

    def linear_term(self, x0: np.ndarray) -> np.ndarray:
        """``(F x0, rho)``."""
        return np.concatenate([self.qp.F @ x0, self.penalties])

    def rhs(self, x0: np.ndarray) -> np.ndarray:
        return self.qp.rhs(x0)

    def solution(self, solver: BuiltSolver, x0: np.ndarray, z: np.ndarray, objective: float,
                 row_duals: np.ndarray, elapsed: float, iters: int, raw: str) -> Solution:
        """The :class:`Solution` of ``z`` (objective without ``x0' Y x0``; multipliers of the
        rows of ``G``)."""
        qp, n = self.qp, self.qp.n_var
        v = z[:n]
        duals = np.abs(row_duals[self.soft_rows]) if self.soft_rows.size else np.zeros(0)
        return Solution(
            status=Status.OPTIMAL, value=float(objective) + float(x0 @ qp.Y @ x0),
            inputs=qp.inputs(x0, v), states=qp.states(x0, v), stage_costs=np.zeros(0),
            solve_time=elapsed, iterations=iters, raw_status=raw,
            problem=solver.problem.name, x0=x0,
            soft_dual_max=float(np.max(duals, initial=0.0)))


class SoftDaqpSolver(BuiltSolver):
    """DAQP on the soft QP (the ``daqp`` backend's solver of a soft problem)."""

    backend_name = "daqp"
    tolerances = CheckTolerances(dynamics=1e-9, constraints=1e-8, value=1e-8)
    checks_value = False  # the value check recalls hard active sets; soft_checked checks it

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None,
                 recall: bool = True, **settings: Any) -> None:
        import daqp

        from hcmpc.solvers.daqp_ import DEFAULT_SETTINGS

        self._daqp = daqp
        self.problem = problem
        self.soft = SoftQP.of(problem, prestabilise)
        self.qp = self.soft.qp
        self.settings = {**DEFAULT_SETTINGS, **settings}
        n = self.soft.n_var
        self._upper = np.concatenate([np.where(np.isfinite(self.soft.ub), self.soft.ub, _INF),
                                      self.qp.w])
        self._lower = np.concatenate([np.where(np.isfinite(self.soft.lb), self.soft.lb, -_INF),
                                      np.full(self.qp.G.shape[0], -_INF)])
        self._sense = np.zeros(n + self.qp.G.shape[0], dtype=np.int32)
        self._A = np.ascontiguousarray(self.soft.G)
        #: solves abandoned by a signal hold it until they end (hcmpc.interrupts)
        self._busy = threading.Lock()
        #: solved in a worker thread (a signal acts at once) only where a solve may be long
        self._large = n * (n + self.qp.G.shape[0]) > INTERRUPTIBLE_SIZE

    def _daqp_call(self, x0: np.ndarray) -> tuple[Any, ...]:
        soft, n = self.soft, self.soft.n_var
        with self._busy:
            self._upper[n:] = soft.rhs(x0)
            return self._daqp.solve(soft.H, soft.linear_term(x0), self._A, self._upper,
                                    self._lower, self._sense, **self.settings)

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        soft, n = self.soft, self.soft.n_var
        start = time.perf_counter()
        z, fval, exitflag, info = interruptible(self._daqp_call, x0) if self._large \
            else self._daqp_call(x0)
        elapsed = time.perf_counter() - start
        iters = int(info.get("iterations", 0))
        if exitflag not in (1, 2):
            from hcmpc.solvers.daqp_ import _STATUS

            return self.failed(x0, Status.from_code(_STATUS, exitflag), f"exitflag {exitflag}",
                               elapsed, iters, f"DAQP exitflag {exitflag} on the soft QP")
        lam = np.asarray(info.get("lam", np.zeros(0)), dtype=float)
        return soft.solution(self, x0, np.asarray(z, dtype=float), fval, lam[n:], elapsed,
                             iters, f"exitflag {exitflag}")


class SoftOsqpSolver(BuiltSolver):
    """OSQP on the soft QP (the ``osqp`` backend's solver of a soft problem)."""

    backend_name = "osqp"
    writes_output = True
    tolerances = CheckTolerances(dynamics=1e-9, constraints=1e-7, value=1e-8)
    checks_value = False

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None,
                 **settings: Any) -> None:
        import osqp
        import scipy.sparse as sp

        from hcmpc.solvers.osqp_ import DEFAULT_SETTINGS

        self.problem = problem
        self.soft = soft = SoftQP.of(problem, prestabilise)
        self.qp = soft.qp
        n, m = soft.n_var, soft.G.shape[0]
        self._u = np.concatenate([soft.ub, np.zeros(m)])
        self._busy = threading.Lock()
        self._solver = osqp.OSQP()
        self._solver.setup(P=sp.csc_matrix(np.triu(soft.H)), q=np.zeros(n),
                           A=sp.csc_matrix(np.vstack([np.eye(n), soft.G])),
                           l=np.concatenate([soft.lb, np.full(m, -np.inf)]), u=self._u,
                           **{**DEFAULT_SETTINGS, **SOFT_OSQP_SETTINGS, **settings})

    def _run(self) -> Any:
        try:
            return self._solver.solve(raise_error=False)
        except TypeError:  # OSQP < 1.0 has no raise_error
            return self._solver.solve()

    def _osqp_call(self, x0: np.ndarray) -> Any:
        """Update and solve under ``_busy`` (an abandoned solve is waited for); once more from
        a cold start when the warm one ends inaccurate."""
        from hcmpc.solvers.osqp_ import map_status

        soft, n = self.soft, self.soft.n_var
        with self._busy:
            self._u[n:] = soft.rhs(x0)
            self._solver.update(q=soft.linear_term(x0), u=self._u)
            res = self._run()
            if map_status(str(res.info.status)) is not Status.OPTIMAL:
                self._solver.warm_start(x=np.zeros(n), y=np.zeros(self._u.size))
                res = self._run()
            return res

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        from hcmpc.solvers.osqp_ import map_status

        soft, n = self.soft, self.soft.n_var
        start = time.perf_counter()
        res = interruptible(self._osqp_call, x0)  # a signal is acted on at once
        elapsed = time.perf_counter() - start
        raw, iters = str(res.info.status), int(res.info.iter)
        status = map_status(raw)
        z = np.asarray(res.x, dtype=float) if res.x is not None else np.zeros(0)
        if status is not Status.OPTIMAL or z.shape != (n,) or not np.all(np.isfinite(z)):
            status = Status.NUMERICAL_ERROR if status is Status.OPTIMAL else status
            return self.failed(x0, status, raw, elapsed, iters, f"OSQP on the soft QP: {raw}")
        y = np.asarray(res.y, dtype=float)
        return soft.solution(self, x0, z, float(res.info.obj_val), y[n:], elapsed, iters, raw)
