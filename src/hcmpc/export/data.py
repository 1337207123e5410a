"""The exported controller's data: the condensed QP as a least-distance problem in ``x``.

The controller solves the condensed QP of eq:VN_Ntilde
(:mod:`hcmpc.transcription.condensed`), the same QP as the Python ``daqp``
backend,

.. math::

    \\min_v \\tfrac12 v^\\top H v + x^\\top F^\\top v + x^\\top Y x
    \\quad \\text{s.t.}\\quad A v \\le b_0 + B_x x,

with ``A`` stacking the finite simple bounds (``v <= ub``, ``-v <= -lb``) and
the general rows ``G v <= w + S x``. With ``H = R^T R`` and
``z = R v + R^{-T} F x`` it is the least-distance problem

.. math::

    \\min_z \\tfrac12 |z|^2 \\quad \\text{s.t.}\\quad M z \\le d_0 + D_x x,
    \\qquad M = A R^{-1},\\; D_x = B_x + A H^{-1} F,

whose rows are scaled to unit norm, and the controller's outputs are affine in
``(x, z)``: ``u_0 = K_x x + K_z z`` and
``V(x) = \\tfrac12 |z|^2 + x^\\top V_x x`` with ``V_x = Y - \\tfrac12 F^\\top H^{-1} F``.
Everything here is computed once, at export time; the C code only evaluates
``d_0 + D_x x``, solves and applies the two affine maps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.solvers.daqp_ import DEFAULT_SETTINGS as DAQP_SETTINGS
from hcmpc.transcription.condensed import CondensedQP

#: a row of ``A R^{-1}`` with a norm below this fraction of the largest one does not depend on
#: the decision variables: it is a condition on ``x`` alone (checked before the solve)
FIXED_ROW = 1e-13
#: most QP variables (``N * nu``) an export takes: the C solver's dense workspace holds
#: ``2 nz^2`` doubles and the source ``m nz`` constants (about 25 bytes each), so 1000
#: variables are 16 MB of static memory and tens of MB of C text
MAX_VARIABLES = 1000
#: magnitude the C arithmetic stays below for states within :func:`state_range` (its square
#: is still a finite double, so ``x' Vx x`` and ``|z|^2`` do not overflow there)
RANGE_LIMIT = 1e150


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the exported dual active-set solver (``hcmpc_ldp.c``).

    Attributes
    ----------
    max_iter : int
        Iteration limit (working-set changes); DAQP's default limit.
    primal_tol : float
        Accepted violation of a unit-norm row of ``M z <= d``.
    dual_tol : float
        Accepted negative multiplier.
    dep_tol : float
        A row joining the working set is linearly dependent on it when the
        squared distance of its (unit) row to the set's span is below this.
    """

    max_iter: int = DAQP_SETTINGS["iter_limit"]
    primal_tol: float = 1e-11
    dual_tol: float = 1e-13
    dep_tol: float = 1e-12


@dataclass(frozen=True)
class ExportData:
    """Arrays of the exported controller (see the module docstring).

    Attributes
    ----------
    M : ndarray, shape (m, nz)
        Unit rows of the least-distance problem.
    d0, Dx : ndarrays, shapes (m,) and (m, nx)
        Its right-hand side ``d0 + Dx x``.
    fixed_d0, fixed_Dx : ndarrays, shapes (k,) and (k, nx)
        Rows that do not depend on ``v``: ``x`` is refused (infeasible) when
        ``fixed_d0 + fixed_Dx x < 0``.
    Kx, Kz : ndarrays, shapes (nu, nx) and (nu, nz)
        ``u_0 = Kx x + Kz z``.
    Vx : ndarray, shape (nx, nx)
        ``V(x) = 0.5 |z|^2 + x' Vx x``.
    problem : str
        The exported problem's name.
    prestabilised : bool
        Whether the QP was condensed with the LQR pre-stabilisation.
    settings : SolverSettings
    """

    M: np.ndarray
    d0: np.ndarray
    Dx: np.ndarray
    fixed_d0: np.ndarray
    fixed_Dx: np.ndarray
    Kx: np.ndarray
    Kz: np.ndarray
    Vx: np.ndarray
    problem: str
    prestabilised: bool
    settings: SolverSettings = SolverSettings()

    @property
    def nx(self) -> int:
        return int(self.Kx.shape[1])

    @property
    def nu(self) -> int:
        return int(self.Kx.shape[0])

    @property
    def nz(self) -> int:
        return int(self.Kz.shape[1])

    @property
    def m(self) -> int:
        return int(self.M.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """The constant arrays written into the C source, by name."""
        return {"M": self.M, "D0": self.d0, "DX": self.Dx, "FIXED_D0": self.fixed_d0,
                "FIXED_DX": self.fixed_Dx, "KX": self.Kx, "KZ": self.Kz, "VX": self.Vx}


def state_range(data: ExportData) -> float:
    """``HCMPC_X_MAX``: the largest ``|x_i|`` the exported ``hcmpc_step`` accepts.

    ``RANGE_LIMIT / max(1, r, sqrt(v))`` with ``r`` the largest absolute row sum
    of ``Dx``, ``fixed_Dx`` and ``Kx`` and ``v`` the absolute sum of ``Vx``: for
    states within it every product the C code forms with ``x`` stays below
    :data:`RANGE_LIMIT` in magnitude, so no right-hand side, input or value
    overflows (a state beyond returns ``HCMPC_STATE_OUT_OF_RANGE``,
    :mod:`hcmpc.export.status`).
    """
    rows = [np.abs(a).sum(axis=1) for a in (data.Dx, data.fixed_Dx, data.Kx) if a.size]
    row = max((float(r.max()) for r in rows), default=0.0)
    quad = float(np.sqrt(np.abs(data.Vx).sum())) if data.Vx.size else 0.0
    return RANGE_LIMIT / max(1.0, row, quad)


def check_size(problem: Any) -> None:
    """Refuse a problem whose QP has more than :data:`MAX_VARIABLES` variables (``N * nu``).

    Cheap (no condensing): the CLI calls it before it builds the controller.

    Raises
    ------
    ConfigError
        (field ``horizon.N``) naming the variables and the limit.
    """
    nz = problem.N * problem.nu
    if nz > MAX_VARIABLES:
        raise ConfigError(
            "horizon.N", f"N = {problem.N} gives the exported QP {nz} variables (N * nu = "
            f"{problem.N} * {problem.nu}); hcmpc export writes a dense solver for at most "
            f"{MAX_VARIABLES} (its workspace grows like the square, its C source like rows * "
            "variables): use a shorter horizon")


def exportable_qp(controller: HCMPC | MPC) -> CondensedQP:
    """The condensed QP ``controller`` solves, or a :class:`ConfigError` saying why there is none.

    Raises
    ------
    ConfigError
        (field ``model``) for a nonlinear model, a non-quadratic cost or a
        non-affine constraint: the export writes C for QPs only; (field
        ``horizon.N``) for more than :data:`MAX_VARIABLES` QP variables.
    """
    problem = controller.solver.problem
    if not problem.is_linear_quadratic:
        raise ConfigError(
            "model", f"hcmpc export writes C for linear-quadratic problems only (linear "
            f"dynamics, quadratic cost, affine sets); {problem.name} is not one (nonlinear "
            "models are not exported: solve them in Python)")
    if problem.is_soft:  # the C solver is the hard QP's: it has no slacks
        label = next(seg.label for seg in problem.schedule.segments if seg.soft)
        raise ConfigError(f"sets.{label}.soft", f"hcmpc export writes C for hard sets only; "
                          f"{label} of {problem.name} is soft (solve soft sets in Python with "
                          "a backend that supports them, or make the set hard)")
    check_size(problem)
    qp = controller.solver.condensed()
    if qp is None:  # pragma: no cover - every linear-quadratic problem condenses
        raise ConfigError("model", f"{problem.name} has no condensed QP")
    return qp


def export_data(controller: HCMPC | MPC, settings: SolverSettings | None = None) -> ExportData:
    """The :class:`ExportData` of ``controller``'s condensed QP (see the module docstring)."""
    return qp_data(exportable_qp(controller), controller.solver.problem.name, settings)


def qp_data(qp: CondensedQP, name: str, settings: SolverSettings | None = None) -> ExportData:
    """The :class:`ExportData` of the condensed QP ``qp`` of the problem called ``name``."""
    n, nx = qp.n_var, qp.F.shape[1]
    upper = sla.cholesky(qp.H, lower=False)  # H = R' R
    R_inv = sla.solve_triangular(upper, np.eye(n), lower=False)
    Hinv_F = R_inv @ (R_inv.T @ qp.F)
    ub, lb = np.flatnonzero(np.isfinite(qp.ub)), np.flatnonzero(np.isfinite(qp.lb))
    eye = np.eye(n)
    A = np.vstack([eye[ub], -eye[lb], qp.G])
    b0 = np.concatenate([qp.ub[ub], -qp.lb[lb], qp.w])
    Bx = np.vstack([np.zeros((ub.size + lb.size, nx)), qp.S])
    M = A @ R_inv
    D = Bx + A @ Hinv_F
    norms = np.linalg.norm(M, axis=1)
    fixed = norms <= FIXED_ROW * (norms.max() if norms.size else 0.0)
    keep = ~fixed
    scale = norms[keep]
    Kx = qp.Psi[0] - qp.Theta[0] @ Hinv_F
    Vx = qp.Y - 0.5 * qp.F.T @ Hinv_F
    return ExportData(
        M=M[keep] / scale[:, None], d0=b0[keep] / scale, Dx=D[keep] / scale[:, None],
        fixed_d0=b0[fixed], fixed_Dx=D[fixed], Kx=Kx, Kz=qp.Theta[0] @ R_inv,
        Vx=0.5 * (Vx + Vx.T), problem=name,
        prestabilised=qp.prestabilised, settings=settings or SolverSettings())
