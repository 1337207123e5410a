"""OSQP backend on the condensed QP, for cross-checking the DAQP path.

OSQP is a first-order method; with 1e-10 tolerances its optimal values agree
with DAQP to about 1e-8 relative. It solves the same well-conditioned
(pre-stabilised where needed) condensed QP as ``daqp``, and its predicted
states and inputs come from the QP's prediction maps.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import interruptible
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.options import Option, tol_option
from hcmpc.solvers.verify import CheckTolerances
from hcmpc.transcription.condensed import condense

DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-10,
    "eps_rel": 1e-10,
    "max_iter": 200000,
    "polishing": False,  # OSQP prints to stdout when polishing; tolerances suffice
    "verbose": False,
}

_F, _B = "float", "bool"
#: OSQP's settings (OSQP >= 1.0 names) and the ``prestabilise`` choice of the condensing; the
#: ranges are OSQP's own (validate_settings) with finite caps where OSQP has none (``scaling``
#: is a count of equilibration passes made at setup: 1e9 of them never end)
OPTIONS = {
    **{name: tol_option(f"OSQP setting {name}", 1e-3) for name in (
        "eps_abs", "eps_rel", "eps_prim_inf", "eps_dual_inf")},
    "rho": Option(_F, "OSQP step size rho", positive=True, le=1e6),
    "sigma": Option(_F, "OSQP regularisation sigma", positive=True, le=1.0),
    "delta": Option(_F, "OSQP polishing regularisation delta", positive=True, le=1.0),
    "alpha": Option(_F, "OSQP relaxation parameter in (0, 2)", positive=True, le=1.99),
    "adaptive_rho_tolerance": Option(_F, "OSQP setting adaptive_rho_tolerance", ge=1.0,
                                     le=1e6),
    "adaptive_rho_fraction": Option(_F, "OSQP setting adaptive_rho_fraction", positive=True,
                                    le=1.0),
    "time_limit": Option(_F, "OSQP time limit per solve [s]", positive=True),
    "max_iter": Option("int", "OSQP iteration limit", positive=True),
    "scaling": Option("int", "OSQP equilibration passes", ge=0, le=100),
    "adaptive_rho_interval": Option("int", "OSQP setting adaptive_rho_interval", ge=0),
    "polish_refine_iter": Option("int", "OSQP setting polish_refine_iter", ge=0, le=1000),
    "check_termination": Option("int", "OSQP setting check_termination", ge=0),
    **{name: Option(_B, f"OSQP setting {name}") for name in (
        "adaptive_rho", "polishing", "warm_starting", "scaled_termination")},
    "verbose": Option(_B, "OSQP's progress output (written to stderr)"),
    "prestabilise": Option(_B, "condense with u = K x + v (default: by conditioning)"),
}


#: OSQP's status texts (matched by :func:`map_status`, which also reads variants)
STATUS = {
    "solved": Status.OPTIMAL, "solved inaccurate": Status.ACCEPTABLE,
    "primal infeasible": Status.INFEASIBLE, "primal infeasible inaccurate": Status.INFEASIBLE,
    "dual infeasible": Status.NUMERICAL_ERROR, "dual infeasible inaccurate":
        Status.NUMERICAL_ERROR, "maximum iterations reached": Status.MAX_ITERATIONS,
    "run time limit reached": Status.TIME_LIMIT, "problem non convex": Status.NUMERICAL_ERROR,
    "interrupted": Status.SOLVER_ERROR, "unsolved": Status.SOLVER_ERROR,
}


def map_status(text: str) -> Status:
    """Map OSQP's status text to :class:`Status` (unknown: solver error).

    ``solved inaccurate`` is :attr:`Status.ACCEPTABLE`; a primal-infeasibility
    verdict (accurate or not) is :attr:`Status.INFEASIBLE`, which
    :meth:`~hcmpc.solvers.base.BuiltSolver.solve` confirms or refutes by LP.
    """
    text = text.lower()
    if text == "solved":
        return Status.OPTIMAL
    if text == "solved inaccurate":
        return Status.ACCEPTABLE
    if "infeasible" in text and "dual" not in text:
        return Status.INFEASIBLE
    if "maximum iterations" in text:
        return Status.MAX_ITERATIONS
    if "time limit" in text:
        return Status.TIME_LIMIT
    if "dual infeasible" in text or "non convex" in text:
        return Status.NUMERICAL_ERROR  # H is positive definite: numerical trouble
    return Status.SOLVER_ERROR  # unsolved, interrupted, unknown


class OsqpSolver(BuiltSolver):
    """OSQP on the condensed QP (see the module docstring)."""

    backend_name = "osqp"
    writes_output = True  # C-level logs: on stderr (hcmpc.solvers._output)
    tolerances = CheckTolerances(dynamics=1e-9, constraints=1e-7, value=1e-8)

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None,
                 **settings: Any) -> None:
        import osqp

        self.problem = problem
        self.qp = qp = condense(problem, prestabilise)
        opts = {**DEFAULT_SETTINGS, **settings}
        self._A = sp.csc_matrix(np.vstack([np.eye(qp.n_var), qp.G]))
        self._l = np.concatenate([qp.lb, np.full(qp.G.shape[0], -np.inf)])
        self._u = np.concatenate([qp.ub, np.zeros(qp.G.shape[0])])
        data = {"P": sp.csc_matrix(np.triu(qp.H)), "q": np.zeros(qp.n_var), "A": self._A,
                "l": self._l, "u": self._u}
        self._busy = threading.Lock()
        # setup (its scaling passes) and every solve run in a worker thread: OSQP releases
        # the GIL, so SIGINT/SIGTERM stop the run at once (hcmpc.interrupts), not when a
        # solve of up to max_iter iterations ends (a small QP once answered after 44 s)
        self._solver = interruptible(self._setup, osqp, data, opts)

    def _setup(self, osqp: Any, data: dict, opts: dict) -> Any:
        """A set-up OSQP workspace (OSQP < 1.0 names ``polishing`` ``polish``)."""
        solver = osqp.OSQP()
        try:
            solver.setup(**data, **opts)
        except (TypeError, ValueError) as err:
            if "polishing" not in opts:
                raise ConfigError("solver.options", f"OSQP rejected the settings: {err}") from err
            opts["polish"] = opts.pop("polishing")
            try:
                solver = osqp.OSQP()
                solver.setup(**data, **opts)
            except (TypeError, ValueError) as err2:
                raise ConfigError("solver.options", f"OSQP rejected the settings: {err2}") from err
        return solver

    def _osqp_solve(self, x0: np.ndarray, warm_start: Solution | None) -> Any:
        """Update the workspace and solve; under ``_busy``, so an abandoned solve is waited for."""
        qp = self.qp
        with self._busy:
            self._u[qp.n_var :] = qp.w + qp.S @ x0
            self._solver.update(q=qp.F @ x0, u=self._u)
            if warm_start is not None and warm_start.success \
                    and warm_start.inputs.shape == (qp.N, self.problem.nu):
                v0 = warm_start.inputs
                if qp.gain is not None:  # v_j = u_j - K x_j
                    v0 = v0 - warm_start.states[:-1] @ qp.gain.T
                self._solver.warm_start(x=v0.reshape(-1))
            try:
                return self._solver.solve(raise_error=False)
            except TypeError:  # OSQP < 1.0 has no raise_error
                return self._solver.solve()

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        qp = self.qp
        start = time.perf_counter()
        res = interruptible(self._osqp_solve, x0, warm_start)  # a signal is acted on at once
        elapsed = time.perf_counter() - start
        raw = str(res.info.status)
        status = map_status(raw)
        iters = int(res.info.iter)
        v = np.asarray(res.x, dtype=float) if res.x is not None else np.zeros(0)
        if status is not Status.OPTIMAL or v.shape != (qp.n_var,) or not np.all(np.isfinite(v)):
            if status is Status.OPTIMAL:
                status = Status.NUMERICAL_ERROR
            return self.failed(x0, status, raw, elapsed, iters, f"OSQP: {raw}")
        return Solution(
            status=status, value=float(res.info.obj_val) + float(x0 @ qp.Y @ x0),
            inputs=qp.inputs(x0, v), states=qp.states(x0, v), stage_costs=np.zeros(0),
            solve_time=elapsed, iterations=iters, raw_status=raw, problem=self.problem.name,
            x0=x0,
        )


class OsqpBackend(Backend):
    name = "osqp"
    options = OPTIONS
    requires = ("osqp",)
    status_map = STATUS

    def supports(self, problem: OptimalControlProblem) -> str:
        return "" if problem.is_linear_quadratic else "OSQP solves linear-quadratic problems only"

    def build(self, problem: OptimalControlProblem, **options: Any) -> OsqpSolver:
        if problem.is_soft:  # slack variables (hcmpc.solvers.soft_qp)
            from hcmpc.solvers.soft_qp import SoftOsqpSolver

            return SoftOsqpSolver(problem, **self.checked_options(options))  # type: ignore[return-value]
        return OsqpSolver(problem, **self.checked_options(options))
