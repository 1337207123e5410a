"""Closed-loop controllers compared by the benchmark: hcmpc backends and two peers.

Every controller has ``reset()`` (forget the previous solution) and
``step(x) -> (u, iterations)``; ``step`` includes the controller's own
warm-start bookkeeping, so the benchmark times what a user's loop pays.
A failed solve raises :class:`ControllerFailure`.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.trajectory import shift
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box
from hcmpc.solution import Solution


class ControllerFailure(RuntimeError):
    """A controller could not produce an input."""


class HcmpcController:
    """An hcmpc backend with the closed loop's shifted warm start (as :func:`hcmpc.simulate`)."""

    def __init__(self, ocp: OptimalControlProblem, backend: str, **options: Any) -> None:
        from hcmpc.solvers.base import build_solver

        start = time.perf_counter()
        self.solver = build_solver(ocp, backend, **options)
        #: wall time of building the solver (code generation and compiling included)
        self.build_s = time.perf_counter() - start
        self._model_step = ocp.dynamics.step
        self.prev: Solution | None = None
        #: RTI steps that fell back to a converged solve (since the last reset)
        self.fallbacks = 0

    def info(self) -> dict:
        """What the build reports: ``compiled``, ``compile_s``, ``cache_hit``, ``c_source_kb``.

        A library that does not time its own compilation (the ``export-c``
        backend's :class:`~hcmpc.export.build.CompiledController`) reports the
        wall time of the whole build as ``compile_s``; what a library does not
        know (``cache_hit``, its source size) is left out, never guessed.
        """
        out: dict[str, Any] = {}
        lib = getattr(self.solver, "library", None)
        if hasattr(self.solver, "compiled"):
            out["compiled"] = bool(self.solver.compiled)
        if lib is not None:
            compile_time = getattr(lib, "compile_time", None)
            out["compile_s"] = round(self.build_s if compile_time is None else compile_time, 3)
            if getattr(lib, "cache_hit", None) is not None:
                out["cache_hit"] = lib.cache_hit
            if getattr(lib, "source_chars", None) is not None:
                out["c_source_kb"] = lib.source_chars // 1000
        if getattr(self.solver, "is_approximate", False):
            out["approximate"] = True
        return out

    def reset(self) -> None:
        self.prev = None
        self.fallbacks = 0

    def step(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        ws = shift(self.prev, self._model_step) if self.prev is not None else None
        sol = self.solver.solve(x, warm_start=ws, check=False)
        if not sol.success:
            raise ControllerFailure(f"{sol.status.value}: {sol.raw_status} {sol.message}".strip())
        if sol.raw_status.startswith("rti-fallback"):
            self.fallbacks += 1
        self.prev = sol
        return sol.first_input, sol.iterations


def _parts(constraint) -> list:
    if constraint is None:
        return []
    if isinstance(constraint, Intersection):
        return [leaf for part in constraint.parts for leaf in _parts(part)]
    return [constraint]


class CasadiIpoptController:
    """Plain CasADi ``Opti`` + IPOPT with default options (multiple shooting).

    Written as a CasADi user would: states and inputs as ``Opti`` variables,
    the constraint of each predicted state as ``subject_to``, IPOPT defaults
    (only its printing switched off), and the previous solution shifted by one
    step as the initial guess.
    """

    def __init__(self, ocp: OptimalControlProblem) -> None:
        N, nx, nu = ocp.N, ocp.nx, ocp.nu
        f = ocp.dynamics.casadi_function()
        l = ocp.cost.casadi_function()
        opti = ca.Opti()
        X = opti.variable(nx, N + 1)
        U = opti.variable(nu, N)
        P = opti.parameter(nx)
        opti.subject_to(X[:, 0] == P)
        J: Any = 0
        inputs = ocp.inputs
        for k in range(N):
            opti.subject_to(X[:, k + 1] == f(X[:, k], U[:, k]))
            J = J + l(X[:, k], U[:, k])
            if isinstance(inputs, Box):
                opti.subject_to(opti.bounded(inputs.lower, U[:, k], inputs.upper))
            else:
                opti.subject_to(ca.mtimes(ca.DM(inputs.H), U[:, k]) <= inputs.h)
        for j, constraint in enumerate(ocp.schedule.constraints(), start=1):
            if constraint is not None:
                opti.subject_to(constraint.expressions(X[:, j - 1], X[:, j]) <= 0)
        opti.minimize(J)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
        self.opti, self.X, self.U, self.P = opti, X, U, P
        self._f = f
        self._N = N
        self.prev: tuple[np.ndarray, np.ndarray] | None = None

    def info(self) -> dict:
        return {"solver": "casadi.Opti + ipopt (defaults)"}

    def reset(self) -> None:
        self.prev = None

    def step(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        opti = self.opti
        opti.set_value(self.P, x)
        if self.prev is None:
            opti.set_initial(self.X, np.tile(x[:, None], (1, self._N + 1)))
            opti.set_initial(self.U, 0.0)
        else:
            Xp, Up = self.prev
            Xs = np.hstack([Xp[:, 1:], np.asarray(self._f(Xp[:, -1], Up[:, -1]))])
            Us = np.hstack([Up[:, 1:], Up[:, -1:]])
            Xs[:, 0] = x
            opti.set_initial(self.X, Xs)
            opti.set_initial(self.U, Us)
        try:
            sol = opti.solve()
        except RuntimeError as err:
            raise ControllerFailure(f"IPOPT: {opti.stats().get('return_status', err)}") from err
        Xv = np.asarray(sol.value(self.X)).reshape(-1, self._N + 1)
        Uv = np.asarray(sol.value(self.U)).reshape(-1, self._N)
        self.prev = (Xv, Uv)
        return Uv[:, 0].copy(), int(opti.stats().get("iter_count", 0))


class DoMPCController:
    """do-mpc (``do_mpc.controller.MPC``, discrete model, IPOPT) for the same problem.

    do-mpc puts its nonlinear constraints on every stage; the HC-MPC
    schedule (``X1`` only on ``x_1 .. x_{N-Ntilde+1}``) is imposed by editing
    its NLP between ``prepare_nlp()`` and ``create_nlp()``: box parts of the
    state constraints become bounds of exactly those states, the other parts
    rows ``g(x_{j-1}, x_j) <= 0``. Before each step the previous solution is
    shifted by one stage (do-mpc would otherwise restart from the unshifted
    one, which cuts into the obstacle); do-mpc's own multiplier warm start is
    kept.
    """

    def __init__(self, ocp: OptimalControlProblem, dt: float = 1.0) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        N, nx, nu = ocp.N, ocp.nx, ocp.nu
        f = ocp.dynamics.casadi_function()
        l = ocp.cost.casadi_function()
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", shape=(nx, 1))
        u = model.set_variable("_u", "u", shape=(nu, 1))
        model.set_rhs("x", f(x, u))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = dt
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0}
        mpc.set_objective(lterm=l(x, u), mterm=ca.DM(0))
        inputs = ocp.inputs
        if isinstance(inputs, Box):
            mpc.bounds["lower", "_u", "u"] = inputs.lower
            mpc.bounds["upper", "_u", "u"] = inputs.upper
        mpc.prepare_nlp()
        ox = mpc.opt_x_unscaled
        if not isinstance(inputs, Box):
            for k in range(N):
                mpc.nlp_cons.append(ca.mtimes(ca.DM(inputs.H), ox["_u", k, 0]) - inputs.h)
                mpc.nlp_cons_lb.append(-np.inf * np.ones(inputs.H.shape[0]))
                mpc.nlp_cons_ub.append(np.zeros(inputs.H.shape[0]))
        # do-mpc bounds x_1..x_{N-1} and x_N with its (infinite) state bounds: reset, then
        # bound exactly the states the schedule constrains
        for j in range(1, N + 1):
            mpc.lb_opt_x["_x", j, 0, -1] = -np.inf * np.ones(nx)
            mpc.ub_opt_x["_x", j, 0, -1] = np.inf * np.ones(nx)
        for j, constraint in enumerate(ocp.schedule.constraints(), start=1):
            lo, hi = -np.inf * np.ones(nx), np.inf * np.ones(nx)
            for part in _parts(constraint):
                if isinstance(part, Box):
                    lo, hi = np.maximum(lo, part.lower), np.minimum(hi, part.upper)
                else:
                    expr = part.expressions(ox["_x", j - 1, 0, -1], ox["_x", j, 0, -1])
                    mpc.nlp_cons.append(expr)
                    mpc.nlp_cons_lb.append(-np.inf * np.ones(expr.shape[0]))
                    mpc.nlp_cons_ub.append(np.zeros(expr.shape[0]))
            mpc.lb_opt_x["_x", j, 0, -1] = lo
            mpc.ub_opt_x["_x", j, 0, -1] = hi
        mpc.create_nlp()
        self.mpc = mpc
        self._f = f
        self._N = N
        opt_x = mpc._opt_x
        self._ix = [np.asarray(opt_x.f["_x", k, 0, -1], dtype=int) for k in range(N + 1)]
        self._iu = [np.asarray(opt_x.f["_u", k, 0], dtype=int) for k in range(N)]
        self._n = opt_x.shape[0]
        self._first = True
        self._version = getattr(do_mpc, "__version__", "?")

    def info(self) -> dict:
        return {"solver": f"do-mpc {self._version} (ipopt)"}

    def reset(self) -> None:
        self._first = True
        self.mpc.reset_history()

    def step(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        mpc = self.mpc
        if self._first:
            mpc.x0 = x
            mpc.u0 = np.zeros(len(self._iu[0]))
            mpc.set_initial_guess()
            mpc.flags["initial_run"] = False  # no multipliers from a previous run
            self._first = False
        else:
            w = np.asarray(mpc.opt_x_num.master).reshape(-1)
            ws = w.copy()
            N = self._N
            for k in range(N):
                ws[self._ix[k]] = w[self._ix[k + 1]]
            for k in range(N - 1):
                ws[self._iu[k]] = w[self._iu[k + 1]]
            ws[self._ix[N]] = np.asarray(self._f(w[self._ix[N]], w[self._iu[N - 1]])).reshape(-1)
            mpc.opt_x_num.master = ca.DM(ws)
        u = mpc.make_step(x)
        stats = mpc.solver_stats
        if not stats.get("success", False):
            raise ControllerFailure(f"do-mpc/IPOPT: {stats.get('return_status', 'failed')}")
        return np.asarray(u).reshape(-1), int(stats.get("iter_count", 0))
