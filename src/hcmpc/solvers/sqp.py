"""``sqp``: a converged Gauss-Newton SQP whose iteration loop runs in compiled code.

One call of :meth:`SQPSolver.solve` is one call into a compiled library
(:mod:`hcmpc.transcription.sqp_kernels`): from the warm start's states,
inputs **and multipliers**, Gauss-Newton SQP iterations with full steps run
until the NLP's KKT residuals (primal infeasibility, stationarity and
complementarity, the last two scaled like IPOPT's) are below ``tol``
(default 1e-10, so that certificates, which take differences and ratios of
value functions, can use it). Each iteration's QP is solved by a structured
dual active-set method on Riccati recursions, started from the active set of
the multipliers (:mod:`hcmpc.transcription._sqp_qp`); HPIPM's interior-point
method takes over for a QP it cannot solve. The returned states are the SQP's
own multiple-shooting variables, the multipliers those of the last QP.

Safeguards: when the loop does not converge within ``max_iter`` iterations
or a QP fails (for example an infeasible linearisation), a converged solve
with ``init_backend`` (``ipopt``, tolerance 1e-10) is made from the same warm
start instead (``raw_status`` ``sqp-fallback ...``; ``fallback=False``
returns the failure). Without a warm start of the same horizon the loop
starts from ``x_0`` held with zero input. Without a C compiler or the HPIPM
that ships with CasADi every solve is made by ``init_backend`` (logged once).

The compiled library depends on the dynamics, the cost and the constraint
leaves only, not on the horizon, so every horizon of a problem family shares
one build (the auxiliary problems of certificates: one compile per family).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from hcmpc import interrupts
from hcmpc.interrupts import interruptible
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Multipliers, Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.options import (
    COMPILER_FLAGS,
    Option,
    tol_option,
    trusted_solver_options,
    trusting_solver_options,
)
from hcmpc.backends import fallback_backends
from hcmpc.solvers.verify import TIGHT

log = logging.getLogger(__name__)

#: the loop's return codes (4: the exported controller's time budget, hcmpc.export.sqp_source)
STATUS = {0: Status.OPTIMAL, 1: Status.MAX_ITERATIONS, 2: Status.NUMERICAL_ERROR,
          3: Status.NUMERICAL_ERROR, 4: Status.TIME_LIMIT}
STATUS_NAMES = {0: "converged", 1: "iteration limit", 2: "QP failed",
                3: "evaluation failed or not finite", 4: "time budget"}
#: HPIPM's modes, in the order of its ``hpipm_mode`` enum
HPIPM_MODES = ("speed_abs", "speed", "balance", "robust")

#: the sqp backend's options
OPTIONS = {
    "tol": tol_option("KKT tolerance (primal, scaled stationarity and complementarity; "
                      "default 1e-10)", default=1e-10),
    "max_iter": Option("int", "SQP iteration limit (default 100; at most 10000: the first "
                       "solve of a small problem does not see signals)", positive=True,
                       le=10000, default=100),
    "active_set": Option("bool", "solve the QPs by the structured active set first "
                         "(default true; false: HPIPM only)", default=True),
    "qp_tol": tol_option("HPIPM's residual tolerances (default 1e-11)", default=1e-11),
    "hpipm_mode": Option("str", "HPIPM's mode (default 'speed')", choices=HPIPM_MODES, default="speed"),
    "init_backend": Option("str", "backend of fallback solves (default 'ipopt')",
                           choices=fallback_backends(), default="ipopt"),
    "init_options": Option("dict", "options of that backend"),
    "fallback": Option("bool", "converged solve with init_backend when the loop fails "
                       "(default true)", default=True),
    "flags": COMPILER_FLAGS,
}


class SQPSolver(BuiltSolver):
    """Compiled Gauss-Newton SQP for one problem (see the module docstring).

    Parameters
    ----------
    problem : OptimalControlProblem
    tol : float
        KKT tolerance (default 1e-10).
    max_iter : int
        SQP iteration limit (default 100).
    active_set : bool
        Structured active-set QPs with HPIPM as the fallback (default), or HPIPM only.
    qp_tol : float
        HPIPM's tolerances (default 1e-11).
    hpipm_mode : str
        ``"speed_abs"``, ``"speed"`` (default), ``"balance"`` or ``"robust"``.
    init_backend : str
        Backend of the fallback solves (default ``"ipopt"``).
    init_options : dict, optional
        Its options.
    fallback : bool
        Fall back to ``init_backend`` when the loop fails (default True).
    flags : tuple of str
        C compiler flags.
    """

    backend_name = "sqp"
    writes_output = True  # C-level logs: on stderr (hcmpc.solvers._output)
    compiled_check = True
    #: hcmpc's own check (relative 1e-8), whatever ``tol`` is set to
    tolerances = TIGHT

    def __init__(self, problem: OptimalControlProblem, tol: float = 1e-10, max_iter: int = 100,
                 active_set: bool = True, qp_tol: float = 1e-11, hpipm_mode: str = "speed",
                 init_backend: str = "ipopt", init_options: dict | None = None,
                 fallback: bool = True, flags: tuple[str, ...] | None = None) -> None:
        from hcmpc.compilation import DEFAULT_FLAGS
        from hcmpc.transcription import sqp_kernels as sk
        from hcmpc.transcription.layout import StageLayout

        start = time.perf_counter()
        self.problem = problem
        self.tol = float(tol)
        self.fallback = bool(fallback)
        self._init_backend = init_backend
        from hcmpc.backends import get_backend

        # checked now (an unknown option fails at build), built on the first fallback
        self._init_options = get_backend(init_backend).checked_options(dict(init_options or {}))
        self._trusted = trusted_solver_options()  # what the caller allowed, for that build
        self._init_solver: BuiltSolver | None = None
        self.layout = layout = StageLayout(problem)
        self.kernels = kset = sk.kernel_set(layout)
        lib = sk.load_library(kset, tuple(flags) if flags is not None else DEFAULT_FLAGS)
        self.library = None if lib is None else lib.library
        self.compiled = lib is not None
        N, nx, nu = problem.N, problem.nx, problem.nu
        ids = sk.stage_kernels(layout, kset)
        self._rows = [sum(kset.rows[i] for i in stage) for stage in ids]
        self._offsets = np.concatenate([[0], np.cumsum(self._rows)]).astype(int)
        ng = int(self._offsets[-1])
        self.X = np.zeros((N + 1, nx))
        self.U = np.zeros((N, nu))
        self.PI = np.zeros((N, nx))
        self.LG = np.zeros(max(ng, 1))
        self.NX = np.zeros((N + 1, nx))
        self.NU = np.zeros((N, nu))
        self._x0 = np.zeros(nx)
        self._opts = np.array([self.tol, int(max_iter), float(qp_tol), 100, 10.0,
                               1.0 if active_set else 0.0, 1e-12, 50 * (N + 1)])
        self._stats = np.zeros(16)
        self._u_lb, self._u_ub = layout.lbu, layout.ubu
        self._mem: int | None = None
        self._busy = threading.Lock()
        #: solves run in a worker thread once one took longer than interrupts.SLOW_SOLVE, or
        #: from the start for a large problem (the compiled loop does not see signals)
        self._slow = N * (nx + nu) ** 2 > interrupts.INTERRUPTIBLE_SIZE // 100
        if lib is None:
            log.info("sqp backend for %s: no compiled SQP (C compiler or CasADi's HPIPM "
                     "missing); every solve is made by %s", problem.name, init_backend)
        else:
            self._dll = lib.dll
            nk = np.array([len(s) for s in ids], dtype=np.int32)
            kid = np.array([i for s in ids for i in s] + [0], dtype=np.int32)
            bounds = [np.ascontiguousarray(a, dtype=float)
                      for a in (layout.lbx, layout.ubx, layout.lbu, layout.ubu)]
            sizes = np.array(kset.sizes, dtype=np.int64)
            mem = lib.dll.hc_sqp_create(N, nx, nu, nk.ctypes.data, kid.ctypes.data,
                                        *(b.ctypes.data for b in bounds), sizes.ctypes.data,
                                        HPIPM_MODES.index(hpipm_mode))
            if not mem:
                raise MemoryError("sqp: cannot allocate the solver's workspace")
            self._mem = mem
            self._args = [mem] + [a.ctypes.data for a in (
                self._x0, self.X, self.U, self.PI, self.LG, self.NX, self.NU, self._opts,
                self._stats)]
        self.build_time = time.perf_counter() - start

    def __del__(self) -> None:
        mem, self._mem = getattr(self, "_mem", None), None
        if mem:
            self._dll.hc_sqp_free(mem)

    # ------------------------------------------------------------------ warm start
    def _load(self, x0: np.ndarray, warm: Solution | None) -> bool:
        N = self.problem.N
        ok = warm is not None and warm.success and warm.inputs.shape == self.U.shape \
            and warm.states.shape == self.X.shape
        if ok:
            assert warm is not None
            self.X[:] = warm.states
            self.U[:] = warm.inputs
        else:
            self.X[:] = x0
            self.U[:] = 0.0
        mult = warm.multipliers if ok and warm is not None else None
        if mult is not None and mult.dynamics.shape == self.PI.shape \
                and len(mult.rows) == N + 1:
            self.PI[:] = mult.dynamics
            self.NX[:] = mult.states
            self.NU[:] = mult.inputs
            for k, rows in enumerate(mult.rows):
                a, b = self._offsets[k], self._offsets[k + 1]
                self.LG[a:b] = rows if rows.size == b - a else 0.0
        else:
            for arr in (self.PI, self.LG, self.NX, self.NU):
                arr[:] = 0.0
        self._x0[:] = x0
        return ok

    def multipliers(self) -> Multipliers:
        """The current multipliers as a :class:`~hcmpc.solution.Multipliers` (copies)."""
        off = self._offsets
        rows = tuple(self.LG[off[k]:off[k + 1]].copy() for k in range(self.problem.N + 1))
        return Multipliers(self.PI.copy(), rows, self.NX.copy(), self.NU.copy())

    def backends_used(self) -> tuple[str, ...]:
        """``sqp``, and ``init_backend`` once a solve has fallen back to it."""
        if self._init_solver is None:
            return (self.backend_name,)
        return (self.backend_name, *self._init_solver.backends_used())

    # ------------------------------------------------------------------ solve
    def _fallback(self, x0: np.ndarray, warm: Solution | None, why: str,
                  elapsed: float) -> Solution:
        if self._init_solver is None:
            from hcmpc.solvers.base import build_solver

            with trusting_solver_options(self._trusted):
                self._init_solver = build_solver(self.problem, self._init_backend,
                                                 **self._init_options)
        sol = self._init_solver.solve(x0, warm_start=warm, check=False)
        message = f"{why}; {sol.message}" if sol.message else why
        return Solution(
            status=sol.status, value=sol.value, inputs=sol.inputs, states=sol.states,
            stage_costs=sol.stage_costs, solve_time=sol.solve_time + elapsed,
            iterations=sol.iterations,
            raw_status=f"sqp-fallback ({self._init_backend}): {sol.raw_status}",
            problem=sol.problem, x0=x0, message=message)

    def _locked_solve(self, x0: np.ndarray, warm_start: Solution | None) -> int:
        """Load the warm start and run the compiled loop; under ``_busy``, so a solve that a
        signal abandoned is waited for before its buffers are written again."""
        with self._busy:
            self._load(x0, warm_start)
            return int(self._dll.hc_sqp_solve(*self._args))

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        if self._mem is None:
            return self._fallback(x0, warm_start, "no compiled SQP", 0.0)
        start = time.perf_counter()
        if self._slow:  # in a worker thread: a signal stops the run at once (hcmpc.interrupts)
            code = interruptible(self._locked_solve, x0, warm_start)
        else:
            code = self._locked_solve(x0, warm_start)
        elapsed = time.perf_counter() - start
        self._slow = self._slow or elapsed > interrupts.SLOW_SOLVE
        st = self._stats
        iters = int(st[1])
        status = STATUS.get(code, Status.SOLVER_ERROR)
        raw = (f"sqp: {STATUS_NAMES.get(code, f'code {code}')} ({iters} iterations, "
               f"{int(st[12])} active-set / {int(st[13])} HPIPM QPs)")
        if status is not Status.OPTIMAL:
            why = (f"{raw}; KKT residuals primal {st[3]:.2g}, stationarity {st[4]:.2g}, "
                   f"complementarity {st[5]:.2g}")
            if int(st[13]):
                why += f"; last HPIPM status {int(st[7])}"
            if self.fallback:
                return self._fallback(x0, warm_start, why, elapsed)
            return self.failed(x0, status, raw, elapsed, iters, why)
        return Solution(
            status=status, value=float(st[6]),
            inputs=np.clip(self.U, self._u_lb, self._u_ub), states=self.X.copy(),
            stage_costs=np.zeros(0), solve_time=elapsed, iterations=iters, raw_status=raw,
            problem=self.problem.name, x0=x0, multipliers=self.multipliers())


class SQPBackend(Backend):
    name = "sqp"
    options = OPTIONS
    requires = ("casadi",)
    status_map = STATUS

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def build(self, problem: OptimalControlProblem, **options: Any) -> SQPSolver:
        return SQPSolver(problem, **self.checked_options(options))
