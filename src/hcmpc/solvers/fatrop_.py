"""fatrop backend: a structure-exploiting interior-point NLP solver with compiled derivatives.

fatrop (through CasADi) factorises the KKT system stage by stage with a
Riccati recursion, so its linear algebra grows linearly with the horizon. The
NLP is written in the stage-interleaved layout of :mod:`hcmpc.solvers.codegen`;
its whole oracle (values, Jacobian, gradient and Lagrangian Hessian) is
generated from per-stage kernels, compiled to C once and cached on disk. When
no C compiler is present the same NLP is solved from CasADi's interpreted
expression graph (same solutions, several times slower), with a logged notice.

Warm starts use the given solution's states and inputs plus a small initial
barrier parameter (``mu_init_warm``, default 1e-4): fatrop has no multiplier
warm start, and a small ``mu_init`` is what makes a shifted primal guess pay off.
The tolerance defaults to :data:`~hcmpc.solvers.options.FATROP_TOL`: tighter tolerances make
fatrop stall in inertia correction near the optimum on the quadrotor example (the optimal
values then still agree with IPOPT at 1e-10 to about 1e-7 relative).

This module also provides ``ipopt-compiled``: IPOPT fed with the same compiled
stage-wise Jacobian, gradient and Hessian.

Both report the solver's own predicted states (the multiple-shooting
variables ``x_0 .. x_N`` of the stage-wise NLP) and its own objective, which
:meth:`~hcmpc.solvers.base.BuiltSolver.solve` checks against the trajectory:
never an open-loop re-simulation of the inputs, which amplifies round-off like
``rho(A)^N`` for unstable dynamics. fatrop's ``StopAtAcceptablePoint`` is
:attr:`~hcmpc.solution.Status.ACCEPTABLE`, never optimal.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.codegen import DEFAULT_FLAGS, CompiledLibrary, compile_library, generate_source
from hcmpc.solvers.options import COMPILER_FLAGS, FATROP_OPTIONS, FATROP_TOL, Option, tol_option
from hcmpc.solvers.verify import LOOSEST
from hcmpc.transcription.multiple_shooting import initial_guess
from hcmpc.transcription.structured import StructuredOCP

log = logging.getLogger(__name__)

#: fatrop's return codes (``IpSolverReturnFlag``; -1 is an exception in the CasADi interface)
_STATUS = {
    0: Status.OPTIMAL,  # Success
    1: Status.MAX_ITERATIONS,  # MaxIterExceeded
    2: Status.NUMERICAL_ERROR,  # StopAtTinyStep
    3: Status.ACCEPTABLE,  # StopAtAcceptablePoint (as IPOPT's Solved_To_Acceptable_Level)
    4: Status.INFEASIBLE,  # LocalInfeasibility
    5: Status.NUMERICAL_ERROR,  # FeasiblePointFound (restoration ended without optimality)
    6: Status.NUMERICAL_ERROR,  # DivergingIterates
    7: Status.NUMERICAL_ERROR,  # ErrorInStepComputation
    8: Status.SOLVER_ERROR,  # InvalidOption
    9: Status.SOLVER_ERROR,  # InternalError
    10: Status.SOLVER_ERROR,  # Unknown
    -1: Status.SOLVER_ERROR,  # exception inside the CasADi interface
}
_NAMES = {
    0: "Success", 1: "MaxIterExceeded", 2: "StopAtTinyStep", 3: "StopAtAcceptablePoint",
    4: "LocalInfeasibility", 5: "FeasiblePointFound", 6: "DivergingIterates",
    7: "ErrorInStepComputation", 8: "InvalidOption", 9: "InternalError", 10: "Unknown",
    -1: "Exception",
}

#: the last iterate's violation beyond which a fatrop failure says the problem may be infeasible
FEASIBILITY_TOL = LOOSEST.constraints


def map_status(code: Any) -> Status:
    """Map a fatrop return code to :class:`Status` (unknown codes: solver error)."""
    return Status.from_code(_STATUS, code)


def status_name(code: Any) -> str:
    try:
        return _NAMES.get(int(code), f"code {code}")
    except (TypeError, ValueError):
        return str(code)


def build_library(ocp: StructuredOCP, kind: str, functions: dict[str, ca.Function],
                  compile: bool, flags: tuple[str, ...]) -> CompiledLibrary | None:
    """Generate and compile (cached) ``functions`` for ``ocp``; ``None`` means interpreted."""
    if not compile:
        return None
    name = f"hcmpc_{kind}_N{ocp.N}_nx{ocp.nx}_nu{ocp.nu}"
    return compile_library(generate_source(list(functions.values()), name), name, flags)


class Buffered:
    """A CasADi function called through preallocated numpy buffers (no conversions)."""

    def __init__(self, fun: ca.Function, inputs: dict[str, np.ndarray],
                 outputs: dict[str, np.ndarray]) -> None:
        self.fun = fun
        self.buffer, self.trigger = fun.buffer()
        self.inputs, self.outputs = inputs, outputs
        for name, arr in inputs.items():
            self.buffer.set_arg(fun.index_in(name), memoryview(arr))  # type: ignore[call-arg,arg-type]
        for name, arr in outputs.items():
            self.buffer.set_res(fun.index_out(name), memoryview(arr))  # type: ignore[call-arg,arg-type]

    def __call__(self) -> None:
        self.trigger()

    def stats(self) -> dict:
        return self.buffer.stats()


class StructuredNLPSolver(BuiltSolver):
    """Shared solve logic of the nlpsol-based structured backends."""

    problem: OptimalControlProblem
    ocp: StructuredOCP
    writes_output = True  # C-level logs: on stderr (hcmpc.solvers._output)

    def _setup_buffers(self) -> None:
        ocp = self.ocp
        self._w0 = np.zeros(ocp.nw)
        self._p = np.zeros(ocp.nx)
        self._lbx, self._ubx = ocp.lbw.copy(), ocp.ubw.copy()
        self._lbg, self._ubg = ocp.lbg.copy(), ocp.ubg.copy()
        self._w = np.zeros(ocp.nw)
        self._f = np.zeros(1)
        self._g = np.zeros(ocp.lbg.size)

    def _bind(self, solver: ca.Function) -> Buffered:
        return Buffered(
            solver,
            {"x0": self._w0, "p": self._p, "lbx": self._lbx, "ubx": self._ubx,
             "lbg": self._lbg, "ubg": self._ubg},
            # all results bound: some plugins write through null result pointers
            {"x": self._w, "f": self._f, "g": self._g, "lam_x": np.zeros(self.ocp.nw),
             "lam_g": np.zeros(self.ocp.lbg.size), "lam_p": np.zeros(self.ocp.nx)},
        )

    def _pick(self, warm: bool) -> Buffered:  # pragma: no cover - abstract
        raise NotImplementedError

    def _raw(self, stats: dict) -> tuple[Status, str, int]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        ocp = self.ocp
        states, inputs = initial_guess(self.problem, x0, warm_start)
        # the same test as initial_guess: a successful solution of this horizon
        warm = warm_start is not None and warm_start.success \
            and warm_start.inputs.shape[0] == ocp.N
        self._w0[ocp.x_index] = states
        self._w0[ocp.u_index] = inputs
        self._w0[ocp.x_index[0]] = x0
        self._p[:] = x0
        call = self._pick(warm)
        start = time.perf_counter()
        try:
            call()
        except RuntimeError as err:
            return self.failed(x0, Status.SOLVER_ERROR, "exception", time.perf_counter() - start,
                               0, str(err))
        elapsed = time.perf_counter() - start
        status, raw, iters = self._raw(call.stats())
        w, g = self._w, self._g
        finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(g)))
        if status is not Status.OPTIMAL or not finite:
            detail = f"{self.backend_name}: {raw}"
            if finite and g.size:
                stage, label, amount = ocp.worst_violation(g, w)
                detail += f"; largest violation {amount:.3g} of {label} at x_{stage}"
                if status is Status.MAX_ITERATIONS and amount > FEASIBILITY_TOL:
                    detail += " (the last iterate is infeasible: the problem may be infeasible)"
            if status is Status.OPTIMAL:
                status = Status.NUMERICAL_ERROR
            return self.failed(x0, status, raw, elapsed, iters, detail)
        u_opt = np.clip(w[ocp.u_index], ocp.lbw[ocp.u_index], ocp.ubw[ocp.u_index])
        states = w[ocp.x_index]  # a copy (fancy indexing)
        states[0] = x0  # x_0 - x0 = 0 holds to the solver's tolerance; x0 is the definition
        return Solution(
            status=status, value=float(self._f[0]), inputs=u_opt, states=states,
            stage_costs=np.zeros(0), solve_time=elapsed, iterations=iters, raw_status=raw,
            problem=self.problem.name, x0=x0,
        )


#: the oracle functions fatrop's nlpsol loads from a library
_FATROP_ORACLE = ("nlp", "nlp_f", "nlp_grad", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
#: the fatrop backend's own options ("fatrop.<name>" options pass through to fatrop)
FATROP_BACKEND_OPTIONS = {
    "tol": tol_option(f"fatrop's convergence tolerance (default {FATROP_TOL:g})",
                      default=FATROP_TOL),
    "mu_init": Option("float", "initial barrier parameter of a cold solve", positive=True,
                      le=1e6),
    "mu_init_warm": Option("float", "initial barrier parameter of a warm-started solve "
                           "(default 1e-4)", positive=True, le=1e6, default=1e-4),
    "max_iter": Option("int", "iteration limit (default 500)", positive=True, default=500),
    "compile": Option("bool", "compile the NLP oracle to C (default true)", default=True),
    "flags": COMPILER_FLAGS,
}


class FatropSolver(StructuredNLPSolver):
    """fatrop on the stage-wise compiled NLP of one problem.

    Parameters
    ----------
    problem : OptimalControlProblem
    tol : float
        fatrop's ``tol`` (default ``FATROP_TOL``, see the module docstring).
    mu_init, mu_init_warm : float, optional
        Initial barrier parameter of a cold solve (fatrop's default) and of a
        warm-started one (default 1e-4).
    max_iter : int
        Iteration limit (default 500).
    compile : bool
        Compile the oracle to C (default); ``False`` uses the interpreted path.
    flags : tuple of str
        Compiler flags (default ``("-O2",)``).
    **options
        Further ``"fatrop.<name>"`` options, passed through (types checked by
        :class:`FatropBackend`).
    """

    backend_name = "fatrop"
    #: hcmpc's own check (its loosest feasibility: fatrop's default tolerance), whatever ``tol`` is
    tolerances = LOOSEST

    def __init__(self, problem: OptimalControlProblem, tol: float = FATROP_TOL,
                 mu_init: float | None = None, mu_init_warm: float = 1e-4, max_iter: int = 500,
                 compile: bool = True, flags: tuple[str, ...] = DEFAULT_FLAGS,
                 **options: Any) -> None:
        unknown = sorted(k for k in options if not k.startswith("fatrop."))
        if unknown:
            raise ConfigError(
                "solver.options",
                f"unknown fatrop backend options {unknown}; known: "
                f"{sorted(FATROP_BACKEND_OPTIONS)} and 'fatrop.<option>' pass-through",
            )
        self.problem = problem
        start = time.perf_counter()
        self.ocp = StructuredOCP(problem)
        funs = {k: v for k, v in self.ocp.nlp_functions().items() if k in _FATROP_ORACLE}
        self.library = build_library(self.ocp, "fatrop", funs, compile, tuple(flags))
        self.compiled = self.library is not None
        fatrop_opts: dict[str, Any] = {"print_level": 0, "tol": float(tol),
                                       "max_iter": int(max_iter)}
        for key, val in options.items():
            fatrop_opts[key.split(".", 1)[1]] = val
        cold = dict(fatrop_opts)
        if mu_init is not None:
            cold["mu_init"] = float(mu_init)
        warm = dict(fatrop_opts, mu_init=float(mu_init_warm))
        structure = self.ocp.fatrop_structure()
        if self.library is None and compile:
            log.info("fatrop backend for %s runs interpreted (no compiled kernels)", problem.name)
        try:
            self._cold = self._nlpsol(structure, cold)
            self._warm = self._nlpsol(structure, warm)
        except RuntimeError as err:
            raise ConfigError("solver.options", f"fatrop rejected the problem or options: {err}") \
                from err
        self._setup_buffers()
        self._cold_call = self._bind(self._cold)
        self._warm_call = self._bind(self._warm)
        if options:  # fatrop reads pass-through options at its first solve: probe at x = 0
            try:
                self._cold_call()
            except RuntimeError as err:
                raise ConfigError("solver.options", "fatrop rejected the options: "
                                  + str(err).strip().splitlines()[-1]) from err
        self.build_time = time.perf_counter() - start

    def _nlpsol(self, structure: dict, fatrop_opts: dict) -> ca.Function:
        opts: dict[str, Any] = dict(structure, fatrop=fatrop_opts, print_time=False)
        if self.library is not None:
            return ca.nlpsol(f"hc_fatrop_{self.problem.N}", "fatrop", str(self.library.path), opts)
        opts["expand"] = True
        return ca.nlpsol(f"hc_fatrop_{self.problem.N}", "fatrop", self.ocp.nlp_dict(), opts)

    def _pick(self, warm: bool) -> Buffered:
        return self._warm_call if warm else self._cold_call

    def _raw(self, stats: dict) -> tuple[Status, str, int]:
        code = stats.get("return_status", "unknown")
        status = map_status(code)
        if status is Status.OPTIMAL and not stats.get("success", False) and int(code) == 0:
            status = Status.SOLVER_ERROR
        return status, f"{status_name(code)} ({code})", int(stats.get("iter_count", 0))


class FatropBackend(Backend):
    name = "fatrop"
    options = FATROP_BACKEND_OPTIONS
    requires = ("casadi",)
    status_map = _STATUS
    passthrough = "fatrop"
    passthrough_options = FATROP_OPTIONS

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def build(self, problem: OptimalControlProblem, **options: Any) -> FatropSolver:
        return FatropSolver(problem, **self.checked_options(options))
