"""Real-time iteration (RTI): one Gauss-Newton SQP step per call, QP solved by HPIPM.

Each call linearises the problem at the warm start (in closed loop the
shifted previous solution) and solves one structured QP

.. math::

    \\min_{dz}\\ \\tfrac12 dz^\\top \\nabla^2 l\\, dz + \\nabla l^\\top dz \\quad
    \\text{s.t.}\\ \\text{linearised dynamics, path constraints and bounds},\\;
    dx_0 = x_0 - \\bar x_0

(initial-value embedding), with HPIPM through ``casadi.conic``. The QP data
come from one compiled CasADi function of per-stage kernels
(:func:`~hcmpc.transcription.structured_qp.qp_function`); the QP and that
function are called through preallocated buffers, so a call costs one
compiled evaluation, one HPIPM solve and one compiled rollout.

.. warning::

   An RTI :class:`~hcmpc.solution.Solution` is **not a converged optimum**.
   Its inputs are the RTI iterate (``z + dz`` after one QP), its states the
   exact rollout of those inputs from ``x0`` and its ``value`` the sum of
   the stage costs of that rollout: the cost of the RTI iterate, which is
   close to but not equal to ``V(x0)``. ``status`` is OPTIMAL when the QP was
   solved, nothing more. Certificates compare value functions and must not
   use this backend; the built solver says so with ``is_approximate = True``.

Without a usable warm start (the first step of a closed loop) the call makes
a converged solve with the ``ipopt`` backend (or ``fatrop``), whose solution
then seeds the iteration. When HPIPM fails on a QP (a linearisation can be
infeasible), the same converged solve is made instead (``fallback=True``,
``raw_status`` ``rti-fallback ...``) or the failure is returned.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.exceptions import ConfigError, SolverError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.codegen import DEFAULT_FLAGS, CompiledLibrary
from hcmpc.solvers.fatrop_ import Buffered, build_library
from hcmpc.solvers.options import COMPILER_FLAGS, Option, tol_option
from hcmpc.backends import fallback_backends
from hcmpc.solvers.verify import CheckTolerances
from hcmpc.transcription.structured import StructuredOCP

#: HPIPM settings: ``speed_abs``, ``mu0 = 10`` and residual tolerances 1e-6. On the quadrotor
#: (N = 17) this takes 6-7 IPM iterations per QP instead of 9-10 at HPIPM's default
#: tolerances (0.6 instead of 0.8 ms per step) and changes the closed-loop cost by at most
#: 3e-5 relative: one RTI step is only a first-order approximation of the optimum anyway.
DEFAULT_HPIPM = {"mode": "speed_abs", "mu0": 10.0, "iter_max": 50, "res_g_max": 1e-6,
                 "res_b_max": 1e-6, "res_d_max": 1e-6, "res_m_max": 1e-6}
#: the accurate alternative (``hpipm=ACCURATE_HPIPM``): about 60 % slower per step
ACCURATE_HPIPM = {"mode": "speed", "mu0": 100.0, "res_g_max": 1e-6, "res_b_max": 1e-8,
                  "res_d_max": 1e-8, "res_m_max": 1e-8, "iter_max": 50}

#: the HPIPM options of ``hpipm`` (the keys of DEFAULT_HPIPM and ACCURATE_HPIPM)
HPIPM_OPTIONS = {
    "mode": Option("str", "HPIPM's mode", choices=("speed_abs", "speed", "balance", "robust")),
    "mu0": Option("float", "initial barrier parameter", positive=True, le=1e8),
    "iter_max": Option("int", "interior-point iteration limit", positive=True),
    **{key: tol_option(f"HPIPM's {what} residual tolerance", 1e-4) for key, what in (
        ("res_g_max", "stationarity"), ("res_b_max", "equality"), ("res_d_max", "inequality"),
        ("res_m_max", "complementarity"))},
}

#: HPIPM's ``hpipm_status`` codes
_HPIPM_STATUS = {
    0: Status.OPTIMAL,  # SUCCESS
    1: Status.MAX_ITERATIONS,  # MAX_ITER
    2: Status.NUMERICAL_ERROR,  # MIN_STEP
    3: Status.NUMERICAL_ERROR,  # NAN_SOL
    4: Status.INFEASIBLE,  # INCONS_EQ
}
_HPIPM_NAMES = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}


def map_hpipm_status(code: Any) -> Status:
    """Map an HPIPM return code to :class:`Status` (unknown codes: solver error)."""
    return Status.from_code(_HPIPM_STATUS, code)


def hpipm_status_name(code: Any) -> str:
    try:
        return f"{_HPIPM_NAMES.get(int(code), 'UNKNOWN')} ({int(code)})"
    except (TypeError, ValueError):
        return str(code)


def rollout_buffer(ocp: StructuredOCP, lib: CompiledLibrary | None) -> tuple[Buffered, dict]:
    """Compiled (or interpreted) ``rollout(x0, U)`` bound to arrays ``x0``, ``U``, ``X``, ``l``."""
    fun = lib.function("hc_rollout") if lib is not None else ocp.rollout_function()
    arrays = {"x0": np.zeros(ocp.nx), "U": np.zeros((ocp.N, ocp.nu)),
              "X": np.zeros((ocp.N + 1, ocp.nx)), "l": np.zeros(ocp.N)}
    # column-major (nu, N) / (nx, N+1) CasADi matrices are C-order (N, nu) / (N+1, nx) arrays
    return Buffered(fun, {"x0": arrays["x0"], "U": arrays["U"]},
                    {"X": arrays["X"], "l": arrays["l"]}), arrays


class CompiledRollout:
    """Mixin: ``rollout`` through the compiled forward pass bound by :func:`rollout_buffer`.

    The solver sets ``self.ocp``, ``self._rollout`` and ``self._roll``; other
    horizons fall back to :meth:`BuiltSolver.rollout`.
    """

    ocp: StructuredOCP
    _rollout: Buffered
    _roll: dict

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact forward pass of ``inputs`` from ``x0`` in one compiled call."""
        if inputs.shape[0] != self.ocp.N:
            return BuiltSolver.rollout(self, x0, inputs)  # type: ignore[arg-type]
        roll = self._roll
        roll["x0"][:] = x0
        roll["U"][:] = inputs
        self._rollout()
        return roll["X"].copy(), roll["l"].copy()


class RTISolver(CompiledRollout, BuiltSolver):
    """One Gauss-Newton SQP step per call, warm-started from the given solution.

    Parameters
    ----------
    problem : OptimalControlProblem
    hpipm : dict, optional
        HPIPM options (default :data:`DEFAULT_HPIPM`).
    init_backend : str
        Backend of the converged solve used without a warm start:
        ``"ipopt"`` (default, tolerance 1e-10) or ``"fatrop"``.
    init_options : dict, optional
        Options of that backend.
    fallback : bool
        When the QP fails (HPIPM reports an iteration limit, a minimal step or
        an infeasible linearisation), make a converged solve with the
        ``init_backend`` from the warm start instead of failing (default True;
        such a step's ``raw_status`` starts with ``rti-fallback``).
    compile : bool
        Compile the QP-data and rollout functions to C (default).
    flags : tuple of str
        Compiler flags.

    Attributes
    ----------
    is_approximate : bool
        True: solutions are RTI iterates, not converged optima (see the
        module docstring); certificates must not use this solver.
    """

    backend_name = "rti"
    writes_output = True  # C-level logs: on stderr (hcmpc.solvers._output)
    #: the rollout satisfies the dynamics exactly; the predicted states of one SQP step violate
    #: the constraints by the linearisation error (2e-4 relative on the quadrotor at N = 6, far
    #: out on the horizon); more than 1 % means the iterate is unusable
    tolerances = CheckTolerances(dynamics=1e-8, constraints=1e-2, value=1e-8)

    def __init__(self, problem: OptimalControlProblem, hpipm: dict | None = None,
                 init_backend: str = "ipopt", init_options: dict | None = None,
                 fallback: bool = True, compile: bool = True,
                 flags: tuple[str, ...] = DEFAULT_FLAGS) -> None:
        if init_backend not in fallback_backends():
            raise ConfigError("solver.init_backend",
                              f"expected one of {', '.join(map(repr, fallback_backends()))}, "
                              f"got {init_backend!r}")
        self.problem = problem
        start = time.perf_counter()
        ocp = self.ocp = StructuredOCP(problem)
        funs = {"hc_qpdata": ocp.qp_function(), "hc_rollout": ocp.rollout_function()}
        self.library = build_library(ocp, "rti", funs, compile, tuple(flags))
        self.compiled = self.library is not None
        qpdata = self.library.function("hc_qpdata") if self.library else funs["hc_qpdata"]
        h_sp = qpdata.sparsity_out(0)
        a_sp = qpdata.sparsity_out(2)
        opts = dict(ocp.hpipm_structure(), hpipm=dict(DEFAULT_HPIPM, **(hpipm or {})),
                    error_on_fail=False, print_problem=False, print_time=False)
        try:
            self.qp = ca.conic("hc_rti_qp", "hpipm", {"h": h_sp, "a": a_sp}, opts)
        except RuntimeError as err:
            raise ConfigError("solver.hpipm", f"HPIPM rejected the QP or options: {err}") from err
        na, nw = a_sp.size1(), ocp.nw
        # One function for the whole step: QP data, QP, update. Calling the conic inside an MX
        # function needs every result of the call used (HPIPM writes all results; an unused,
        # null one segfaults in casadi 3.8.2), and calling the conic through its own
        # FunctionBuffer skips its per-call setup (stale results), so the QP is wrapped.
        z = ca.MX.sym("z", nw)
        x0 = ca.MX.sym("x0", ocp.nx)
        h, g, a, lba, uba, lbx, ubx = qpdata(z, x0)
        qp = self.qp(h=h, g=g, a=a, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        step = ca.Function("hc_rti_step", [z, x0], [z + qp["x"], qp["cost"], qp["lam_a"],
                                                    qp["lam_x"]],
                           ["z", "x0"], ["z_next", "cost", "lam_a", "lam_x"])
        self._z = np.zeros(nw)
        self._x0 = np.zeros(ocp.nx)
        self._z_next = np.zeros(nw)
        self._step = Buffered(step, {"z": self._z, "x0": self._x0},
                              {"z_next": self._z_next, "cost": np.zeros(1),
                               "lam_a": np.zeros(na), "lam_x": np.zeros(nw)})
        self._qp_mem = self._find_qp_memory()
        self._rollout, self._roll = rollout_buffer(ocp, self.library)
        self._u_lb = ocp.lbw[ocp.u_index]
        self._u_ub = ocp.ubw[ocp.u_index]
        self._init_backend = init_backend
        self.fallback = bool(fallback)
        # built now, not at the first call, so that no step pays for building it
        from hcmpc.solvers.base import build_solver

        self._init_solver: BuiltSolver = build_solver(problem, init_backend,
                                                      **dict(init_options or {}))
        self.build_time = time.perf_counter() - start

    def _find_qp_memory(self) -> int:
        """Index of the conic memory the wrapped step uses (its stats hold the QP status).

        A probe step at ``z = 0, x0 = 0`` (a trivially feasible QP) is made and the
        memory whose call counter moved is returned.
        """
        before = {}
        for mem in range(8):
            try:
                before[mem] = int(self.qp.stats(mem).get("n_call_solver", 0))
            except RuntimeError:
                before[mem] = -1
        self._step()
        for mem in range(8):
            try:
                calls = int(self.qp.stats(mem).get("n_call_solver", 0))
            except RuntimeError:
                continue
            if calls != before[mem]:
                return mem
        raise SolverError("rti: cannot locate the HPIPM statistics of the wrapped QP call "
                          "(CasADi behaviour changed); please report this with your CasADi version")

    # ------------------------------------------------------------------ converged start
    def _converged(self, x0: np.ndarray, warm_start: Solution | None,
                   tag: str = "rti-init", extra_time: float = 0.0,
                   why: str = "") -> Solution:
        sol = self._init_solver.solve(x0, warm_start=warm_start, check=False)
        message = f"{why}; {sol.message}" if why and sol.message else (why or sol.message)
        return Solution(
            status=sol.status, value=sol.value, inputs=sol.inputs, states=sol.states,
            stage_costs=sol.stage_costs, solve_time=sol.solve_time + extra_time,
            iterations=sol.iterations, raw_status=f"{tag} ({self._init_backend}): {sol.raw_status}",
            problem=sol.problem, x0=x0, message=message,
        )

    # ------------------------------------------------------------------ one RTI step
    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        ocp = self.ocp
        if (warm_start is None or not warm_start.success
                or warm_start.inputs.shape != (ocp.N, ocp.nu)
                or warm_start.states.shape != (ocp.N + 1, ocp.nx)):
            return self._converged(x0, warm_start)
        z = self._z
        z[ocp.x_index] = warm_start.states
        z[ocp.u_index] = warm_start.inputs
        self._x0[:] = x0
        start = time.perf_counter()
        try:
            self._step()
        except RuntimeError as err:
            return self.failed(x0, Status.SOLVER_ERROR, "rti: exception",
                               time.perf_counter() - start, 0, str(err))
        stats = self.qp.stats(self._qp_mem)
        code = stats.get("return_status", "unknown")
        raw = hpipm_status_name(code)
        iters = int(stats.get("iter_count", 0))
        status = map_hpipm_status(code)
        if status is Status.OPTIMAL and not stats.get("success", False):
            status = Status.SOLVER_ERROR
        if status is Status.OPTIMAL and not np.all(np.isfinite(self._z_next)):
            status = Status.NUMERICAL_ERROR
        if status is not Status.OPTIMAL:
            if self.fallback:
                return self._converged(x0, warm_start, "rti-fallback",
                                       time.perf_counter() - start,
                                       f"RTI QP (HPIPM) failed ({raw}); converged solve instead")
            return self.failed(x0, status, f"rti: hpipm {raw}", time.perf_counter() - start,
                               iters, f"RTI QP (HPIPM) failed: {raw}")
        roll = self._roll
        roll["x0"][:] = x0
        np.clip(self._z_next[ocp.u_index], self._u_lb, self._u_ub, out=roll["U"])
        self._rollout()
        elapsed = time.perf_counter() - start
        stage_costs = roll["l"].copy()
        return Solution(
            status=status, value=float(stage_costs.sum()), inputs=roll["U"].copy(),
            states=roll["X"].copy(), stage_costs=stage_costs, solve_time=elapsed,
            iterations=iters, raw_status=f"rti: hpipm {raw}", problem=self.problem.name, x0=x0,
            message="RTI iterate (one Gauss-Newton SQP step), not a converged optimum",
        )


#: the rti backend's options
RTI_OPTIONS = {
    "hpipm": Option("dict", "HPIPM options (default DEFAULT_HPIPM)", table=HPIPM_OPTIONS),
    "init_backend": Option("str", "backend of the converged solves",
                           choices=fallback_backends(), default="ipopt"),
    "init_options": Option("dict", "options of that backend"),
    "fallback": Option("bool", "converged solve when the QP fails (default true)", default=True),
    "compile": Option("bool", "compile the QP-data and rollout functions (default true)", default=True),
    "flags": COMPILER_FLAGS,
}


class RTIBackend(Backend):
    name = "rti"
    options = RTI_OPTIONS
    requires = ("casadi",)
    status_map = _HPIPM_STATUS

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def build(self, problem: OptimalControlProblem, **options: Any) -> RTISolver:
        return RTISolver(problem, **self.checked_options(options))
