"""IPOPT backend through CasADi, multiple shooting.

Solves every problem class (nonlinear dynamics, nonconvex sets, CBF
constraints); on linear-quadratic problems it cross-checks the QP backends.
Tolerances default to 1e-10 because certificates take differences and ratios
of value functions.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.transcription import initial_guess, transcribe, worst_violation

_STATUS = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.OPTIMAL,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": Status.MAX_ITERATIONS,
    "Restoration_Failed": Status.NUMERICAL_ERROR,
    "Error_In_Step_Computation": Status.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": Status.NUMERICAL_ERROR,
    "Diverging_Iterates": Status.NUMERICAL_ERROR,
    "Invalid_Number_Detected": Status.NUMERICAL_ERROR,
}

DEFAULT_OPTIONS = {
    "ipopt.tol": 1e-10,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.max_iter": 1000,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
}


def map_status(raw: str) -> Status:
    """Map a CasADi/IPOPT return status to :class:`Status` (unknown: solver error)."""
    return Status.from_code(_STATUS, raw)


class IpoptSolver(BuiltSolver):
    backend_name = "ipopt"
    uses_initial_guess = True

    def __init__(self, problem: OptimalControlProblem, objective_scale: float = 1.0,
                 **options) -> None:
        self.problem = problem
        self.tr = transcribe(problem, objective_scale=objective_scale)
        opts: dict[str, Any] = dict(DEFAULT_OPTIONS)
        for key, val in options.items():
            opts[key if "." in key or key in ("print_time", "expand", "jit") else f"ipopt.{key}"] = val
        opts.setdefault("expand", True)
        try:
            self._solver = ca.nlpsol(f"hc_{problem.N}", "ipopt", self.tr.nlp, opts)
        except RuntimeError as err:
            raise ConfigError("solver.options", f"IPOPT rejected the options: {err}") from err
        self._last_lam: np.ndarray | None = None

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        tr = self.tr
        states, inputs = initial_guess(self.problem, x0, warm_start)
        w0 = tr.pack(states, inputs)
        start = time.perf_counter()
        try:
            res = self._solver(x0=w0, p=x0, lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
        except RuntimeError as err:
            return self.failed(x0, Status.SOLVER_ERROR, "exception", time.perf_counter() - start,
                               0, str(err))
        elapsed = time.perf_counter() - start
        stats = self._solver.stats()
        raw = str(stats.get("return_status", "unknown"))
        status = map_status(raw)
        iters = int(stats.get("iter_count", 0))
        w = np.asarray(res["x"], dtype=float).reshape(-1)
        g = np.asarray(res["g"], dtype=float).reshape(-1)
        if status is Status.OPTIMAL and np.all(np.isfinite(w)):
            stage, label, amount = worst_violation(tr, g)
            if amount > 1e-6:
                status = Status.NUMERICAL_ERROR
                raw += f" (constraint {label} at x_{stage} violated by {amount:.2e})"
        if status is not Status.OPTIMAL or not np.all(np.isfinite(w)):
            detail = raw
            if np.all(np.isfinite(g)) and g.size:
                stage, label, amount = worst_violation(tr, g)
                detail = f"IPOPT: {raw}; largest violation {amount:.3g} of {label} at x_{stage}"
            if status is Status.OPTIMAL:
                status = Status.NUMERICAL_ERROR
            return self.failed(x0, status, raw, elapsed, iters, detail)
        _, u_opt = tr.unpack(w)
        u_opt = np.clip(u_opt, tr.lbw[tr.u_index], tr.ubw[tr.u_index])  # remove 1e-10 bound slack
        states, stage_costs = self.rollout(x0, u_opt)
        return Solution(
            status=status, value=float(np.sum(stage_costs)), inputs=u_opt, states=states,
            stage_costs=stage_costs, solve_time=elapsed, iterations=iters, raw_status=raw,
            problem=self.problem.name, x0=x0,
        )


class IpoptBackend(Backend):
    name = "ipopt"
    install_hint = "pip install casadi"

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def build(self, problem: OptimalControlProblem, **options) -> IpoptSolver:
        return IpoptSolver(problem, **options)
