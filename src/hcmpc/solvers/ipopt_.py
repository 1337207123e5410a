"""IPOPT backend through CasADi, multiple shooting.

Solves every problem class (nonlinear dynamics, nonconvex sets, CBF
constraints); on linear-quadratic problems it cross-checks the QP backends.
Tolerances default to 1e-10 because certificates take differences and ratios
of value functions.

The returned predicted states are IPOPT's own multiple-shooting variables
(``x_1 .. x_N`` are decision variables tied by the dynamics constraints), not
a re-simulation of the inputs, which would amplify round-off by
``rho(A)^N`` for unstable dynamics. ``Solved_To_Acceptable_Level`` is
:attr:`~hcmpc.solution.Status.ACCEPTABLE`, never optimal.
"""

from __future__ import annotations

import re
import time
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.options import CASADI_NLP_OPTIONS, IPOPT_OPTIONS, Option, check_options
from hcmpc.solvers.verify import TIGHT
from hcmpc.transcription.multiple_shooting import infeasibility_detail, initial_guess, transcribe

IPOPT_STATUS = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Feasible_Point_Found": Status.NUMERICAL_ERROR,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "Restoration_Failed": Status.NUMERICAL_ERROR,
    "Error_In_Step_Computation": Status.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": Status.NUMERICAL_ERROR,
    "Diverging_Iterates": Status.NUMERICAL_ERROR,
    "Invalid_Number_Detected": Status.NUMERICAL_ERROR,
    "Not_Enough_Degrees_Of_Freedom": Status.SOLVER_ERROR,
    "Invalid_Problem_Definition": Status.SOLVER_ERROR,
    "Invalid_Option": Status.SOLVER_ERROR,
    "Insufficient_Memory": Status.SOLVER_ERROR,
    "Internal_Error": Status.SOLVER_ERROR,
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
    return Status.from_code(IPOPT_STATUS, raw)


def ipopt_options(backend: str, options: dict[str, Any],
                  own: dict[str, Option] | None = None) -> dict[str, Any]:
    """IPOPT options checked and prefixed: ``"tol"`` and ``"ipopt.tol"`` mean the same option.

    CasADi's own ``print_time``, ``expand`` and ``jit`` stay unprefixed; other
    names without a dot get ``ipopt.``. Types are checked with
    :data:`~hcmpc.solvers.options.IPOPT_OPTIONS`.
    """
    own = dict(own or {})
    named = {}
    for key, val in options.items():
        if not isinstance(key, str) or "." in key or key in CASADI_NLP_OPTIONS or key in own:
            named[key] = val
        else:
            named[f"ipopt.{key}"] = val
    return check_options(backend, named, {**CASADI_NLP_OPTIONS, **own}, "ipopt", IPOPT_OPTIONS)


def rejected(backend: str, err: RuntimeError) -> ConfigError:
    """IPOPT's refusal of an option as one line naming the option."""
    found = re.search(r"No such IPOPT option: (\S+)", str(err))
    if found:
        return ConfigError("solver.options", f"unknown {backend} backend options "
                           f"[{found.group(1)!r}]: IPOPT has no such option")
    last = str(err).strip().splitlines()[-1] if str(err).strip() else str(err)
    return ConfigError("solver.options", f"IPOPT rejected the options: {last}")


def probe_options(backend: str, opts: dict[str, Any]) -> None:
    """Let IPOPT check ``opts`` on a one-variable NLP (before any expensive build)."""
    x = ca.SX.sym("x")
    plain = {k: v for k, v in opts.items() if k not in ("jac_g", "grad_f", "hess_lag")}
    try:
        ca.nlpsol("hc_probe", "ipopt", {"x": x, "f": x * x}, plain)
    except RuntimeError as err:
        raise rejected(backend, err) from err


class IpoptSolver(BuiltSolver):
    """IPOPT on the multiple-shooting NLP of :func:`~hcmpc.transcription.multiple_shooting.transcribe`.

    Parameters
    ----------
    problem : OptimalControlProblem
    objective_scale : float
        The NLP minimises ``sum l / objective_scale`` (default 1).
    **options
        IPOPT options (``"tol"`` or ``"ipopt.tol"``) and CasADi's
        ``print_time``/``expand``/``jit``.
    """

    backend_name = "ipopt"
    writes_output = True  # C-level logs: on stderr (hcmpc.solvers._output)
    #: hcmpc's own check (relative 1e-8), whatever IPOPT's tolerances are set to
    tolerances = TIGHT

    def __init__(self, problem: OptimalControlProblem, objective_scale: float = 1.0,
                 **options: Any) -> None:
        self.problem = problem
        self.tr = transcribe(problem, objective_scale=objective_scale)
        opts: dict[str, Any] = dict(DEFAULT_OPTIONS)
        opts.update(options)
        opts.setdefault("expand", True)
        try:
            self._solver = ca.nlpsol(f"hc_{problem.N}", "ipopt", self.tr.nlp, opts)
        except RuntimeError as err:
            raise rejected(self.backend_name, err) from err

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
        finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(g)))
        if status is not Status.OPTIMAL or not finite:
            detail = f"IPOPT: {raw}"
            if finite and g.size:
                detail += "; " + infeasibility_detail(self.problem, tr, g, w, x0)
            if status is Status.INFEASIBLE:
                detail += " (IPOPT converged to a point of local infeasibility)"
            if status is Status.OPTIMAL:
                status = Status.NUMERICAL_ERROR
            return self.failed(x0, status, raw, elapsed, iters, detail)
        x_opt, u_opt = tr.unpack(w)
        u_opt = np.clip(u_opt, tr.lbw[tr.u_index], tr.ubw[tr.u_index])  # remove 1e-10 bound slack
        lam = np.abs(np.asarray(res["lam_g"], dtype=float).reshape(-1)[tr.soft_rows])
        return Solution(
            status=status, value=float(res["f"]) * tr.objective_scale, inputs=u_opt,
            states=np.vstack([x0[None, :], x_opt]), stage_costs=np.zeros(0),
            solve_time=elapsed, iterations=iters, raw_status=raw, problem=self.problem.name,
            x0=x0, soft_dual_max=float(np.max(lam, initial=0.0)) * tr.objective_scale,
        )


#: the ipopt backend's own options (IPOPT's pass through as ``"tol"`` or ``"ipopt.tol"``)
IPOPT_BACKEND_OPTIONS = {
    "objective_scale": Option("float", "the NLP minimises sum l / objective_scale",
                              positive=True, default=1.0),
}


class IpoptBackend(Backend):
    name = "ipopt"
    options = IPOPT_BACKEND_OPTIONS
    requires = ("casadi",)
    status_map = IPOPT_STATUS
    passthrough = "ipopt"
    passthrough_options = IPOPT_OPTIONS

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def validate(self, problem: OptimalControlProblem, options: Mapping[str, Any]) -> None:
        opts = dict(DEFAULT_OPTIONS)
        opts.update(ipopt_options(self.name, dict(options), dict(self.options)))
        probe_options(self.name, {k: v for k, v in opts.items() if k not in self.options})

    def build(self, problem: OptimalControlProblem, **options: Any) -> IpoptSolver:
        return IpoptSolver(problem, **ipopt_options(self.name, options, dict(self.options)))
