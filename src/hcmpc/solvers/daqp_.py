"""DAQP backend: dual active-set solver on the well-conditioned condensed QP.

The default for linear-quadratic problems. The QP is condensed by
:func:`~hcmpc.transcription.condensed.condense`, pre-stabilised by the LQR gain when
the plain Hessian would be ill-conditioned (unstable dynamics over long
horizons), and the predicted states and inputs come from its prediction maps,
never from an open-loop rollout. An active-set method ends on the exact KKT
point of its final working set, so value functions are exact up to
linear-algebra round-off, which certificates (differences and ratios of value
functions) need.

With a warm start that carries an active set (the closed loop's previous
solution), that set is tried first by :class:`~hcmpc.solvers.recall.ActiveSetRecall`
(``raw_status`` ``"recall"``): its KKT point is verified primal and dual
feasible in ``O(N)`` work, so the common closed-loop step does not pay DAQP's
``O(N^2)`` iteration on the dense QP. Otherwise DAQP starts from that set.

A DAQP infeasibility verdict is confirmed by LPs over the stages (which also
name the first infeasible predicted state); a refuted one is reported as a
numerical error (:meth:`~hcmpc.solvers.base.BuiltSolver.solve`).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from hcmpc import interrupts
from hcmpc.interrupts import interruptible
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.options import Option, tol_option
from hcmpc.solvers.recall import ActiveSetRecall
from hcmpc.solvers.verify import CheckTolerances
from hcmpc.transcription.condensed import CondensedQP, condense

_STATUS = {
    1: Status.OPTIMAL,
    2: Status.OPTIMAL,  # soft-optimal: only with soft constraints, which we do not use
    -1: Status.INFEASIBLE,  # confirmed by an LP in BuiltSolver.solve
    -2: Status.NUMERICAL_ERROR,  # cycling
    -3: Status.NUMERICAL_ERROR,  # unbounded (cannot happen with H > 0)
    -4: Status.MAX_ITERATIONS,
    -5: Status.NUMERICAL_ERROR,  # nonconvex
    -6: Status.NUMERICAL_ERROR,  # initial working set infeasible
}

DEFAULT_SETTINGS = {"primal_tol": 1e-12, "dual_tol": 1e-12, "iter_limit": 2000}
#: exit flags after which one retry with a relaxed primal tolerance is made
_RETRY = (-1, -2, -6)  # infeasible, cycling, infeasible initial working set
#: DAQP's primal feasibility tolerances of those retries (the solution check still applies)
RELAXED_TOLS = (1e-8, 1e-6)

#: the daqp and daqp-fast backends' options
OPTIONS = {
    "primal_tol": tol_option("DAQP primal feasibility tolerance (default 1e-12)",
                             default=DEFAULT_SETTINGS["primal_tol"]),
    "dual_tol": tol_option("DAQP dual feasibility tolerance (default 1e-12)",
                           default=DEFAULT_SETTINGS["dual_tol"]),
    "iter_limit": Option("int", "DAQP iteration limit (default 2000)", positive=True,
                         default=DEFAULT_SETTINGS["iter_limit"]),
    "zero_tol": tol_option("DAQP zero tolerance"),
    "pivot_tol": tol_option("DAQP pivot tolerance", 1e-2),
    "prestabilise": Option("bool", "condense with u = K x + v (default: by conditioning)"),
    "recall": Option("bool", "try the warm start's active set first (default true)",
                     default=True),
}
_INF = 1e30  # DAQP's infinity


class DaqpSolver(BuiltSolver):
    """Condensed QP solved by DAQP, warm-started from the previous working set.

    Parameters
    ----------
    problem : OptimalControlProblem
    prestabilise : bool, optional
        Force (``True``) or forbid (``False``) pre-stabilised condensing; by
        default :func:`~hcmpc.transcription.condensed.condense` decides.
    recall : bool
        Try a warm start's active set with :class:`ActiveSetRecall` first (default).
    **settings
        DAQP settings (``primal_tol``, ``dual_tol``, ``iter_limit``, ...).
    """

    backend_name = "daqp"
    tolerances = CheckTolerances(dynamics=1e-9, constraints=1e-8, value=1e-8)

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None,
                 recall: bool = True, **settings: Any) -> None:
        import daqp

        self._daqp = daqp
        self.problem = problem
        self.qp: CondensedQP = condense(problem, prestabilise)
        self.settings = {**DEFAULT_SETTINGS, **settings}
        self._default = prestabilise is None and self.settings == DEFAULT_SETTINGS
        if prestabilise is None:  # the value check's QP (hcmpc.solvers.value_check) is this one
            self.__dict__["_value_qp"] = self.qp
        self.use_recall = bool(recall) and ActiveSetRecall.affordable(self.qp)
        self._recall: ActiveSetRecall | None = None
        qp = self.qp
        n = qp.n_var
        self._A = np.ascontiguousarray(qp.G) if qp.G.shape[0] else np.zeros((0, n))
        self._n_rows = qp.G.shape[0]
        has_bounds = bool(np.any(np.isfinite(qp.lb)) or np.any(np.isfinite(qp.ub)))
        self._n_simple = n if has_bounds else 0
        ns = self._n_simple
        self._sense = np.zeros(ns + self._n_rows, dtype=np.int32)
        self._bupper = np.empty(ns + self._n_rows)
        self._blower = np.full(ns + self._n_rows, -_INF)
        if ns:
            self._bupper[:ns] = np.where(np.isfinite(qp.ub), qp.ub, _INF)
            self._blower[:ns] = np.where(np.isfinite(qp.lb), qp.lb, -_INF)
        self._bupper[ns:] = qp.w  # overwritten with w + S x0 at every solve
        self._ub_idx = np.flatnonzero(np.isfinite(qp.ub))
        self._lb_idx = np.flatnonzero(np.isfinite(qp.lb))
        self.n_rows_all = self._ub_idx.size + self._lb_idx.size + self._n_rows
        #: solved in a worker thread: a solve may take long enough that a signal must not wait
        self._large = n * (n + self.n_rows_all) > interrupts.INTERRUPTIBLE_SIZE
        self._busy = threading.Lock()

    def value_unverified(self, sol: Solution) -> bool:
        """A recalled solution is hcmpc's own verified KKT point; DAQP's are checked."""
        return sol.raw_status != "recall"

    def same_as_reference(self) -> bool:
        """With hcmpc's DAQP settings this solver is the value check's reference."""
        return self._default

    @property
    def recall(self) -> ActiveSetRecall:
        """The recall data (built on first use)."""
        if self._recall is None:
            self._recall = ActiveSetRecall(self.qp)
        return self._recall

    def _call(self, f: np.ndarray, sense: np.ndarray,
              settings: dict | None = None) -> tuple[np.ndarray, float, int, dict]:
        """One DAQP solve with the current right-hand side.

        A large QP is solved in a worker thread (:func:`~hcmpc.interrupts.interruptible`),
        so that SIGINT/SIGTERM stop the run at once, not when the solve ends; a solve
        abandoned that way holds ``_busy`` until it ends, so the next one waits for it
        instead of sharing the workspace.
        """
        if not self._large:
            return self._daqp_call(f, sense, settings)
        return interruptible(self._locked_call, f, sense, settings)

    def _locked_call(self, f: np.ndarray, sense: np.ndarray,
                     settings: dict | None) -> tuple[np.ndarray, float, int, dict]:
        with self._busy:
            return self._daqp_call(f, sense, settings)

    def _daqp_call(self, f: np.ndarray, sense: np.ndarray,
                   settings: dict | None) -> tuple[np.ndarray, float, int, dict]:
        """The DAQP solve itself (a fresh workspace each call)."""
        v, fval, exitflag, info = self._daqp.solve(
            self.qp.H, f, self._A, self._bupper, self._blower, sense,
            **(settings or self.settings))
        return v, fval, exitflag, info

    def _guess(self, warm_start: Solution | None) -> np.ndarray | None:
        if warm_start is None or warm_start.active_set is None:
            return None
        active = warm_start.active_set
        if active.dtype != bool or active.shape != (self.n_rows_all,):
            return None
        return active

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        qp = self.qp
        guess = self._guess(warm_start)
        start = time.perf_counter()
        if guess is not None and self.use_recall:
            hit = self.recall.solve(x0, guess)
            if hit is not None:
                return Solution(
                    status=Status.OPTIMAL, value=hit.value, inputs=hit.inputs, states=hit.states,
                    stage_costs=np.zeros(0), solve_time=time.perf_counter() - start,
                    iterations=0, raw_status="recall", problem=self.problem.name, x0=x0,
                    active_set=hit.active,
                    message="KKT point of the warm start's active set (verified optimal)")
        f = qp.F @ x0
        self._bupper[self._n_simple :] = qp.w + qp.S @ x0
        sense = self._sense
        if guess is not None:
            sense = self._sense_of(guess)
        v, fval, exitflag, info = self._call(f, sense)
        raw = f"exitflag {exitflag}"
        for tol in RELAXED_TOLS if exitflag in _RETRY else ():
            # degenerate feasibility (e.g. a state on the boundary of a maximal control
            # invariant X1 leaves a feasible set that is one point up to round-off): retry with
            # DAQP's feasibility tolerance relaxed; BuiltSolver.solve checks the result at 1e-8
            relaxed = dict(self.settings, primal_tol=max(self.settings["primal_tol"], tol))
            v, fval, exitflag, info = self._call(f, self._sense, relaxed)
            raw = f"exitflag {exitflag} (retried from a cold start with primal_tol " \
                  f"{relaxed['primal_tol']:g} after exitflag {raw.split()[1]})"
            if exitflag not in _RETRY:
                break
        elapsed = time.perf_counter() - start
        status = Status.from_code(_STATUS, exitflag)
        iters = int(info.get("iterations", 0))
        if status is not Status.OPTIMAL:
            return self.failed(x0, status, raw, elapsed, iters, f"DAQP exitflag {exitflag}")
        v = np.asarray(v, dtype=float)
        lam = np.asarray(info.get("lam", np.zeros(0)), dtype=float)
        return Solution(
            status=status, value=float(fval) + float(x0 @ qp.Y @ x0), inputs=qp.inputs(x0, v),
            states=qp.states(x0, v), stage_costs=np.zeros(0), solve_time=elapsed,
            iterations=iters, raw_status=raw, problem=self.problem.name, x0=x0,
            active_set=self._active_rows(lam),
        )

    def _active_rows(self, lam: np.ndarray) -> np.ndarray:
        """DAQP's multipliers as active rows (``Solution.active_set``: ub, lb, then ``G``)."""
        ub, lb, ns = self._ub_idx, self._lb_idx, self._n_simple
        out = np.zeros(self.n_rows_all, dtype=bool)
        if ns:
            out[: ub.size] = lam[ub] > 0.0
            out[ub.size : ub.size + lb.size] = lam[lb] < 0.0
        out[ub.size + lb.size :] = lam[ns:] > 0.0
        return out

    def _sense_of(self, active: np.ndarray) -> np.ndarray:
        """DAQP's ``sense`` flags (1: active, 2: at the lower bound) of active rows."""
        ub, lb, ns = self._ub_idx, self._lb_idx, self._n_simple
        sense = np.zeros(ns + self._n_rows, dtype=np.int32)
        if ns:
            sense[ub[active[: ub.size]]] = 1
            sense[lb[active[ub.size : ub.size + lb.size]]] = 3
        sense[ns:] = active[ub.size + lb.size :]
        return sense


class DaqpBackend(Backend):
    name = "daqp"
    options = OPTIONS
    requires = ("daqp",)
    status_map = _STATUS

    def supports(self, problem: OptimalControlProblem) -> str:
        if problem.is_linear_quadratic:
            return ""
        return ("DAQP solves linear-quadratic problems only (linear dynamics, quadratic cost, "
                "affine sets); use 'ipopt'")

    def build(self, problem: OptimalControlProblem, **options: Any) -> DaqpSolver:
        if problem.is_soft:  # slack variables (hcmpc.solvers.soft_qp)
            from hcmpc.solvers.soft_qp import SoftDaqpSolver

            return SoftDaqpSolver(problem, **self.checked_options(options))  # type: ignore[return-value]
        return DaqpSolver(problem, **self.checked_options(options))
