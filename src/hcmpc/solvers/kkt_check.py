"""First-order optimality of a nonlinear solution, checked by hcmpc at its own tolerances.

The residual check (:mod:`hcmpc.solvers.verify`) proves a returned trajectory
feasible, not optimal: a solver whose stopping tolerance was loosened stops at
a feasible point of the wrong value (IPOPT with ``tol = 1e300``: V off by 7e-8
relative on the pendulum, called optimal). For a nonlinear problem there is no
exact KKT point to compare with (the linear-quadratic value check,
:mod:`hcmpc.solvers.value_check`), so :class:`KKTCheck` asks whether the
trajectory satisfies the first-order conditions of eq:VN_Ntilde itself, with
multipliers hcmpc computes, not the solver's:

* the multiple-shooting NLP of :func:`~hcmpc.transcription.multiple_shooting.transcribe`
  (decision variables ``u_0, x_1, ..., u_{N-1}, x_N``; dynamics rows ``f(x_j, u_j) - x_{j+1} = 0``,
  constraint rows ``g <= 0``, input bounds) is evaluated at the trajectory:
  objective gradient ``d``, rows ``g`` and their Jacobian ``J``;
* the rows within :data:`ACTIVE` (relative) of their bound are the active set;
  the multipliers minimise the stationarity residual ``|d + J_A' mu|`` with
  ``mu >= 0`` on inequalities (bounded least squares, so a degenerate active
  set is no false alarm);
* the solution passes when the residual is at most :data:`STATIONARITY`
  relative to ``1 + |d|`` and the complementarity ``sum mu_i slack_i`` at most
  :data:`COMPLEMENTARITY` relative to ``1 + |V|``.

:meth:`~hcmpc.solvers.base.BuiltSolver.solve` runs it on the solutions of a
nonlinear solver built with a stopping tolerance of its own (a declared
tolerance option, :attr:`~hcmpc.solvers.options.Option.tolerance`, other than
the default): with hcmpc's default tolerances the solver's own test is hcmpc's.
"""

from __future__ import annotations

import weakref

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.optimize import lsq_linear
from scipy.sparse.linalg import lsqr

from hcmpc.problem import OptimalControlProblem
from hcmpc.transcription.multiple_shooting import transcribe

#: relative slack below which a row (or an input bound) counts as active
ACTIVE = 1e-5
#: largest accepted stationarity residual, relative to ``1 + max |grad f|``
STATIONARITY = 1e-6
#: largest accepted complementarity ``sum mu_i slack_i``, relative to ``1 + |V|``
COMPLEMENTARITY = 1e-8
#: largest ``variables x active rows`` solved by dense bounded least squares
DENSE = 4 * 10**5

_SHARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def kkt_check(problem: OptimalControlProblem) -> KKTCheck:
    """The :class:`KKTCheck` of ``problem`` (built once, shared by its solvers)."""
    check = _SHARED.get(problem)
    if check is None:
        check = _SHARED[problem] = KKTCheck(problem)
    return check


class KKTCheck:
    """First-order conditions of one problem's NLP at a trajectory (module docstring)."""

    def __init__(self, problem: OptimalControlProblem) -> None:
        tr = transcribe(problem)
        w, p = tr.nlp["x"], tr.nlp["p"]
        fun = ca.Function("hc_kkt", [w, p], [ca.gradient(tr.nlp["f"], w), tr.nlp["g"],
                                             ca.jacobian(tr.nlp["g"], w)])
        try:
            fun = fun.expand()
        except RuntimeError:  # pragma: no cover - a function that cannot expand stays MX
            pass
        self._fun, self._tr = fun, tr
        self._eq = tr.equality | (tr.lbg == tr.ubg)

    def __call__(self, x0: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                 value: float) -> str:
        """What fails the first-order conditions (empty: it passes)."""
        tr = self._tr
        w = tr.pack(states, inputs)
        grad, g, jac = self._fun(w, x0)
        d = np.asarray(grad, dtype=float).reshape(-1)
        g = np.asarray(g, dtype=float).reshape(-1)
        J = sp.csr_matrix(jac.sparse())
        size = 1.0 + max(float(np.abs(w).max(initial=0.0)), float(np.abs(x0).max(initial=0.0)))
        A, slacks, free = self._active(J, g, w, size)
        mu = self._multipliers(A, d, free)
        residual = d + A @ mu if mu.size else d
        stat = float(np.abs(residual).max(initial=0.0)) / (1.0 + float(np.abs(d).max(initial=0.0)))
        comp = float(np.dot(np.abs(mu), slacks)) / (1.0 + abs(value))
        out = []
        if not stat <= STATIONARITY:
            out.append(f"stationarity residual {stat:.3g} (relative, tolerance {STATIONARITY:g})")
        if not comp <= COMPLEMENTARITY:
            out.append(f"complementarity {comp:.3g} (relative, tolerance {COMPLEMENTARITY:g})")
        return "; ".join(out)

    def _active(self, J: sp.csr_matrix, g: np.ndarray, w: np.ndarray,
                size: float) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
        """Columns ``(n, m)`` of the equality and active rows (oriented so that an inequality
        multiplier is >= 0), their slacks and which multipliers are free in sign."""
        tr, n = self._tr, w.size
        eye = sp.identity(n, format="csr")
        blocks, slacks, free = [J[self._eq]], [np.zeros(int(self._eq.sum()))], \
            [np.ones(int(self._eq.sum()), dtype=bool)]
        for bound, sign, values, rows in ((tr.ubg, 1.0, g, J), (tr.lbg, -1.0, g, J),
                                          (tr.ubw, 1.0, w, eye), (tr.lbw, -1.0, w, eye)):
            slack = sign * (bound - values)
            pick = np.isfinite(bound) & (slack <= ACTIVE * size)
            if rows is J:
                pick &= ~self._eq
            idx = np.flatnonzero(pick)
            blocks.append(sign * rows[idx])
            slacks.append(np.maximum(slack[idx], 0.0))
            free.append(np.zeros(idx.size, dtype=bool))
        return (sp.vstack(blocks, format="csr").T.tocsc(), np.concatenate(slacks),
                np.concatenate(free))

    @staticmethod
    def _multipliers(A: sp.csc_matrix, d: np.ndarray, free: np.ndarray) -> np.ndarray:
        """``mu`` minimising ``|d + A mu|`` with ``mu >= 0`` where not ``free``: bounded least
        squares (exact, degenerate active sets included) up to :data:`DENSE` entries; beyond,
        sparse least squares with the inequality multipliers then clipped at 0 (conservative:
        a degenerate active set of a long horizon may be flagged, never a wrong one passed)."""
        n, m = A.shape
        if not m:
            return np.zeros(0)
        if n * m <= DENSE:
            lower = np.where(free, -np.inf, 0.0)
            return lsq_linear(A.toarray(), -d, bounds=(lower, np.full(m, np.inf)),
                              method="bvls", tol=1e-14).x
        mu = lsqr(A, -d, atol=1e-14, btol=1e-14, iter_lim=50 * (n + m))[0]
        return np.where(free, mu, np.maximum(mu, 0.0))
