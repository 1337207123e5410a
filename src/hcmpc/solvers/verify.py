"""The check every returned solution passes: dynamics, constraints and value of its trajectory.

:meth:`hcmpc.solvers.base.BuiltSolver.solve` runs :class:`TrajectoryCheck` on
every solution a backend calls optimal. For the returned states ``x_0 .. x_N``
and inputs ``u_0 .. u_{N-1}`` it evaluates, in one compiled-graph call over
the whole horizon,

* the dynamics residuals of eq:VN_Ntilde (dyn_constr, init_state),
  ``x_0 - x`` and ``x_j - f(x_{j-1}, u_{j-1})``;
* the rows ``g <= 0`` of the input set (inp_constr) on ``u_{j-1}`` and of the
  scheduled state constraint (cbf_constr, ctr2) on ``(x_{j-1}, x_j)``;
* the stage costs ``l(x_j, u_j)``, whose sum is the reported value and is
  compared with the backend's own objective.

Residuals are relative to the trajectory's size ``s``, its largest state or
input entry: ``max |residual| / (1 + s)`` for the dynamics and ``max g / (1 + s)``
for the constraints. A solution beyond a backend's :class:`CheckTolerances` is
reported as :attr:`~hcmpc.solution.Status.INACCURATE`, with the numbers and
the stage.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hcmpc.models.costs import QuadraticCost
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.base import Constraint
from hcmpc.sets.polyhedral import Box
from hcmpc.solvers._check_kernels import NativeStages


@dataclass(frozen=True)
class CheckTolerances:
    """Relative tolerances of the solution check (see the module docstring).

    Attributes
    ----------
    dynamics : float
        Largest accepted relative dynamics residual.
    constraints : float
        Largest accepted relative constraint violation.
    value : float
        Largest accepted ``|V_backend - sum l| / max(1, |sum l|)``.
    """

    dynamics: float = 1e-8
    constraints: float = 1e-8
    value: float = 1e-8


#: the loosest tolerances of any converged backend's solution check (fatrop's feasibility
#: tolerance): constants of hcmpc, never derived from a solver option, so an option can make
#: solutions fail the check but never pass it (docs/solvers.md); the approximate ``rti``,
#: whose iterates no certificate uses, checks constraints at 1e-2
LOOSEST = CheckTolerances(dynamics=1e-6, constraints=1e-6, value=1e-8)
#: the check of the backends whose own tolerance is 1e-10 (ipopt, ipopt-compiled, sqp)
TIGHT = CheckTolerances()


@dataclass(frozen=True)
class CheckReport:
    """Worst relative residuals of one trajectory and its stage costs."""

    stage_costs: np.ndarray
    total: float  # sum of the stage costs
    dynamics: float
    dynamics_stage: int  # j of the worst x_j (0: the initial state)
    violation: float
    violation_stage: int  # j of x_j, or of u_j for an input row
    violation_label: str  # "U" or the schedule segment's label


def _sparse(M: np.ndarray) -> ca.DM:
    """A constant matrix without its zero entries (fewer operations in the SX graph)."""
    return ca.sparsify(ca.DM(M))


def _stage_parts(problem: OptimalControlProblem, xp: Any, x: Any, u: Any) -> tuple[Any, Any]:
    """``x - f(xp, u)`` and ``l(xp, u)``, with sparse constants for linear/quadratic models."""
    dyn, cost = problem.dynamics, problem.cost
    if isinstance(dyn, LinearDynamics):
        B = np.asarray(dyn.B, dtype=float)
        gap = x - ca.mtimes(_sparse(dyn.A), xp) - ca.mtimes(_sparse(B), u)
    else:
        gap = x - dyn.casadi_function()(xp, u)
    if isinstance(cost, QuadraticCost):
        stage = ca.bilin(_sparse(cost.Q), xp, xp) + ca.bilin(_sparse(cost.R), u, u)
    else:
        stage = cost.casadi_function()(xp, u)
    return gap, stage


def _constraint_rows(constraint: Constraint, xp: Any, x: Any) -> Any:
    if constraint.is_affine:
        rows = constraint.affine_rows()
        expr = ca.mtimes(_sparse(rows.E), x) - ca.DM(rows.e)
        return expr + ca.mtimes(_sparse(rows.E_prev), xp) if rows.links_previous else expr
    return ca.SX(constraint.expressions(xp, x))  # type: ignore[arg-type]


def _input_rows(problem: OptimalControlProblem, u: Any) -> list:
    inputs = problem.inputs
    if isinstance(inputs, Box):
        rows = [u[i] - inputs.upper[i] for i in range(inputs.dim) if np.isfinite(inputs.upper[i])]
        rows += [inputs.lower[i] - u[i] for i in range(inputs.dim) if np.isfinite(inputs.lower[i])]
        return rows
    return [ca.mtimes(_sparse(inputs.H), u) - ca.DM(inputs.h)]


class _CasadiEvaluator:
    """All residuals of a (nonlinear) problem in one CasADi function over the horizon.

    Each schedule segment has one stage function ``(x_{j-1}, x_j, u_{j-1}) -> (gap, rows,
    cost)`` mapped over the segment. With ``compiled`` the stage functions are compiled
    through the kernel cache (they do not depend on the horizon, so the problems of one
    family share the library) and mapped in an MX function; otherwise (or when compiling
    fails) the whole horizon is one expanded SX function.
    """

    def __init__(self, problem: OptimalControlProblem, compiled: bool = False) -> None:
        N, nx, nu = problem.N, problem.nx, problem.nu
        xp, x, u = ca.SX.sym("xp", nx), ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        u_rows = ca.vertcat(*_input_rows(problem, u))
        n_u = u_rows.shape[0]
        gap, stage_cost = _stage_parts(problem, xp, x, u)
        segs, start = [], 1
        for seg in problem.schedule.segments:
            rows = None if seg.constraint is None else _constraint_rows(seg.constraint, xp, x)
            segs.append((seg, start, rows))
            start += seg.length
        R = n_u + max(0 if r is None else r.shape[0] for _, _, r in segs) or 1
        stages, self.labels = [], []  # labels: per stage j = 1..N, the label of each ineq row
        for i, (seg, _a, rows) in enumerate(segs):
            parts = [u_rows] + ([] if rows is None else [rows])
            n_rows = 0 if rows is None else rows.shape[0]
            pad = R - n_u - n_rows
            if pad:
                parts.append(-ca.SX.ones(pad))
            stages.append(ca.Function(f"hc_check_s{i}", [xp, x, u],
                                      [gap, ca.vertcat(*parts), stage_cost]))
            self.labels += [["U"] * n_u + [seg.label or "X"] * n_rows + [""] * pad] * seg.length
        self._native: NativeStages | None = None
        if compiled:
            # the stage functions are those of every problem with these parts, whatever N
            family = (problem.dynamics, problem.cost, problem.inputs,
                      *(seg.constraint for seg, _, _ in segs))
            self._native = NativeStages.build(stages, [(a, seg.length) for seg, a, _ in segs],
                                              nx, nu, R, family,
                                              tuple(seg.label or "X" for seg, _, _ in segs))
            if self._native is not None:
                self._dims = (N, nx, nu, R)
                self.dyn, self.ineq = np.zeros((N + 1, nx)), np.zeros((N, R))
                self._cost = np.zeros(N)
                return
        sym = ca.SX.sym
        X, U, p = sym("X", nx, N + 1), sym("U", nu, N), sym("x0", nx)  # type: ignore[operator]
        dyn, ineq, cost = [X[:, 0] - p], [], []
        for stage, (seg, a, _rows) in zip(stages, segs):
            d, g, c = stage.map(seg.length)(X[:, a - 1 : a - 1 + seg.length],
                                            X[:, a : a + seg.length],
                                            U[:, a - 1 : a - 1 + seg.length])
            dyn.append(d)
            ineq.append(g)
            cost.append(c)
        D, G, C = ca.horzcat(*dyn), ca.horzcat(*ineq), ca.horzcat(*cost)
        # fmax skips NaN: a NaN state, input or residual makes the probe non-finite
        probe = ca.sum1(ca.sum2(X)) + ca.sum1(ca.sum2(U)) + ca.sum1(ca.sum2(D)) \
            + ca.sum1(ca.sum2(G))
        summary = ca.vertcat(ca.mmax(ca.fabs(D)), ca.mmax(G), ca.mmax(ca.fabs(X)),
                             ca.mmax(ca.fabs(U)), probe, ca.sum2(C))
        fun = ca.Function("hc_check", [X, U, p], [ca.densify(summary), ca.densify(C),
                                                  ca.densify(D), ca.densify(G)])
        self._buffer, self._trigger = fun.buffer()
        # column-major (nx, N+1) CasADi matrices are C-order (N+1, nx) arrays
        self._summary, self._cost = np.zeros(6), np.zeros(N)
        self.dyn, self.ineq = np.zeros((N + 1, nx)), np.zeros((N, R))
        for i, arr in enumerate((self._summary, self._cost, self.dyn, self.ineq)):
            self._buffer.set_res(i, memoryview(arr))  # type: ignore[call-arg,arg-type]

    def __call__(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> tuple[Any, ...]:
        if self._native is not None:
            D, G, C = self.dyn, self.ineq, self._cost
            self._native(X, U, D, G, C)
            np.subtract(X[0], x0, out=D[0])
            dyn_max = float(np.abs(D).max())
            ineq_max = float(G.max()) if G.size else 0.0
            size = max(float(np.abs(X).max()), float(np.abs(U).max()) if U.size else 0.0)
            total = float(C.sum())
            probe = dyn_max + ineq_max + size + total  # NaN or inf anywhere: not finite
            return C.copy(), total, dyn_max, ineq_max, size, math.isfinite(probe)
        for i, arr in enumerate((X, U, x0)):
            self._buffer.set_arg(i, memoryview(arr))  # type: ignore[call-arg,arg-type]
        self._trigger()
        dyn_max, ineq_max, x_max, u_max, probe, total = self._summary
        return (self._cost.copy(), float(total), dyn_max, ineq_max, max(x_max, u_max),
                math.isfinite(probe))

    def residuals(self, x0: np.ndarray, X: np.ndarray,
                  U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dynamics residuals ``(N+1, nx)`` (row 0: ``x_0 - x``) and rows ``(N, R)``."""
        self(x0, X, U)
        return self.dyn.copy(), self.ineq.copy()


class _LinearEvaluator:
    """The residuals of a linear-quadratic problem as one product with stacked stage rows.

    Each stage ``j = 1..N`` reads ``z_j = (x_{j-1}, x_j, u_{j-1})``. One product
    ``W = Z M - C`` gives, per stage, the dynamics rows ``±[-A, I, -B] z_j``,
    the input rows, the rows of every segment's constraint (``+inf`` right-hand
    side outside the segment), ``±z_j`` (the trajectory's size) and
    ``F z_j`` with ``F'F = blockdiag(Q, 0, R)`` (the stage cost ``|F z_j|^2``).
    Building it costs no symbolic work; evaluating it a few numpy calls.
    """

    def __init__(self, problem: OptimalControlProblem) -> None:
        dyn, cost = problem.dynamics, problem.cost
        assert isinstance(dyn, LinearDynamics) and isinstance(cost, QuadraticCost)
        N, nx, nu = problem.N, problem.nx, problem.nu
        K = 2 * nx + nu

        def block(E_prev: np.ndarray | None, E: np.ndarray | None,
                  Eu: np.ndarray | None, r: int) -> np.ndarray:
            out = np.zeros((r, K))
            for part, cols in ((E_prev, slice(0, nx)), (E, slice(nx, 2 * nx)),
                               (Eu, slice(2 * nx, K))):
                if part is not None:
                    out[:, cols] = part
            return out

        poly = problem.inputs.as_polytope() if isinstance(problem.inputs, Box) \
            else problem.inputs
        keep = np.isfinite(poly.h)
        Hu, hu = poly.H[keep], poly.h[keep]
        gap = block(-dyn.A, np.eye(nx), -np.asarray(dyn.B, dtype=float), nx)
        rows = [gap, -gap, block(None, None, Hu, hu.size)]
        rhs = [np.zeros((N, 2 * nx)), np.tile(hu, (N, 1))]
        labels = ["U"] * hu.size
        start = 1
        for seg in problem.schedule.segments:  # x_a .. x_b
            a, L = start, seg.length
            start += L
            if seg.constraint is None:
                continue
            aff = seg.constraint.affine_rows()
            rows.append(block(aff.E_prev, aff.E, None, aff.count))
            c = np.full((N, aff.count), np.inf)  # rows outside the segment never bind
            c[a - 1 : a - 1 + L] = aff.e
            rhs.append(c)
            labels += [seg.label or "X"] * aff.count
        self.n_dyn, self.n_ineq = 2 * nx, len(labels)
        eye = np.eye(K)
        F = np.zeros((nx + nu, K))  # |F z|^2 = x' Q x + u' R u
        F[:nx, :nx] = np.linalg.cholesky(cost.Q).T
        F[nx:, 2 * nx :] = np.linalg.cholesky(cost.R).T
        self.M = np.ascontiguousarray(np.vstack([*rows, eye, -eye, F]).T)
        self.C = np.ascontiguousarray(np.hstack([*rhs, np.zeros((N, 2 * K + nx + nu))]))
        self._lin = 2 * nx + self.n_ineq + 2 * K  # columns before the cost factor
        self.labels = [labels] * N
        self.nx = nx
        self._ones = np.ones(nx + nu)

    def _rows(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        W = np.concatenate((X[:-1], X[1:], U), axis=1) @ self.M
        W -= self.C
        return W

    def __call__(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray) -> tuple[Any, ...]:
        W = self._rows(X, U)
        colmax = W[:, : self._lin].max(axis=0).tolist()
        d, m = self.n_dyn, self.n_dyn + self.n_ineq
        dyn_max = max(colmax[:d])
        if X[0].tolist() != x0.tolist():
            dyn_max = max(dyn_max, float(np.abs(X[0] - x0).max()))
        ineq_max = max(colmax[d:m]) if m > d else 0.0
        F = W[:, self._lin :]
        cost = np.square(F, out=F) @ self._ones
        size = colmax[m:]  # max of ±z: NaN or inf anywhere in z makes the sum non-finite
        return cost, float(cost.sum()), dyn_max, ineq_max, max(size), math.isfinite(sum(size))

    def residuals(self, x0: np.ndarray, X: np.ndarray,
                  U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dynamics residuals ``(N+1, nx)`` (row 0: ``x_0 - x``) and rows ``(N, R)``."""
        W = self._rows(X, U)
        nx, d = self.nx, self.n_dyn
        return np.vstack([X[0] - x0, W[:, :nx]]), W[:, d : d + self.n_ineq]


_SHARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def trajectory_check(problem: OptimalControlProblem, compiled: bool = False) -> TrajectoryCheck:
    """The :class:`TrajectoryCheck` of ``problem``, built once and shared by its solvers.

    ``compiled`` asks for compiled stage functions (nonlinear problems; solvers that
    compile anyway ask for it); a compiled check, once built, serves every caller.
    """
    check = _SHARED.get(problem)
    if check is None or (compiled and not check.compiled):
        check = _SHARED[problem] = TrajectoryCheck(problem, compiled)
    return check


class TrajectoryCheck:
    """Residuals and stage costs of a trajectory of one :class:`OptimalControlProblem`.

    Linear-quadratic problems are evaluated with numpy (:class:`_LinearEvaluator`,
    nothing symbolic to build), others with one CasADi SX function over the
    horizon (:class:`_CasadiEvaluator`), compiled where asked for.
    """

    def __init__(self, problem: OptimalControlProblem, compiled: bool = False) -> None:
        self.N, self.nx, self.nu = problem.N, problem.nx, problem.nu
        lq = problem.is_linear_quadratic
        self.compiled = compiled and not lq
        self._eval: _LinearEvaluator | _CasadiEvaluator = (
            _LinearEvaluator(problem) if lq else _CasadiEvaluator(problem, self.compiled))

    def __call__(self, x0: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                 locate_above: float = 0.0) -> CheckReport:
        """Check ``states`` (N+1, nx) and ``inputs`` (N, nu) from ``x0``.

        The stage of the worst residual is located only where a relative
        residual exceeds ``locate_above`` (locating costs more than checking).
        """
        if states.shape != (self.N + 1, self.nx) or inputs.shape != (self.N, self.nu):
            raise ValueError(f"states of shape {states.shape} and inputs of shape "
                             f"{inputs.shape} (expected {(self.N + 1, self.nx)} and "
                             f"{(self.N, self.nu)})")
        X = np.ascontiguousarray(states, dtype=float)
        U = np.ascontiguousarray(inputs, dtype=float)
        x0 = np.ascontiguousarray(x0, dtype=float)
        # a successful Solution has finite states and inputs (Solution.__post_init__), so the
        # fast path needs no floating-point error state
        cost, total, dyn_max, ineq_max, size, finite = self._eval(x0, X, U)
        if finite and math.isfinite(total):
            dyn = dyn_max / (1.0 + size)
            viol = max(ineq_max, 0.0) / (1.0 + size)
        else:
            dyn = viol = float("inf")  # NaN or inf in the trajectory: unusable
        dyn_stage = viol_stage = 0
        label = ""
        if dyn > locate_above or viol > locate_above:
            with np.errstate(invalid="ignore", over="ignore"):
                d, g = self._eval.residuals(x0, X, U)
                dyn_stage = int(np.nan_to_num(np.abs(d), nan=np.inf).max(axis=1).argmax())
                if g.size:
                    j, r = np.unravel_index(int(np.nan_to_num(g, nan=np.inf).argmax()), g.shape)
                    label = self._eval.labels[int(j)][int(r)]
                    viol_stage = int(j) if label == "U" else int(j) + 1
        return CheckReport(cost, total, float(dyn), dyn_stage, float(viol), viol_stage, label)


def findings(report: CheckReport, value: float, tol: CheckTolerances) -> list[str]:
    """What fails ``tol`` in ``report`` for a backend objective ``value`` (empty: passes)."""
    out = []
    if not report.dynamics <= tol.dynamics:
        j = report.dynamics_stage
        where = "the initial state x_0" if j == 0 else f"x_{j} = f(x_{j - 1}, u_{j - 1})"
        out.append(f"dynamics residual {report.dynamics:.3g} (relative, tolerance "
                   f"{tol.dynamics:g}) at {where}")
    if not report.violation <= tol.constraints:
        target = f"u_{report.violation_stage}" if report.violation_label == "U" \
            else f"x_{report.violation_stage}"
        out.append(f"constraint {report.violation_label} violated by {report.violation:.3g} "
                   f"(relative, tolerance {tol.constraints:g}) at {target}")
    total = report.total
    gap = abs(value - total) / max(1.0, abs(total))
    if not gap <= tol.value:
        out.append(f"backend value {value!r} differs from the cost of the returned trajectory "
                   f"{total!r} (relative {gap:.3g}, tolerance {tol.value:g})")
    return out
