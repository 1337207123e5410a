"""Result of one finite-horizon solve."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np


class NonFiniteValueError(ValueError):
    """Raised when a backend builds an 'optimal' solution whose value is NaN or inf.

    :meth:`hcmpc.solvers.base.BuiltSolver.solve` turns it into a
    :attr:`Status.NUMERICAL_ERROR` solution, so no NaN is returned as a value.
    """


class Status(enum.Enum):
    """Backend-independent solve status; each backend maps its codes here.

    Only :attr:`OPTIMAL` is a success. :attr:`ACCEPTABLE` is a backend's own
    "converged to a looser tolerance" (IPOPT's ``Solved_To_Acceptable_Level``,
    fatrop's ``StopAtAcceptablePoint``, OSQP's ``solved inaccurate``);
    :attr:`INACCURATE` is a solution the backend called optimal but whose
    trajectory fails the check of :meth:`hcmpc.solvers.base.BuiltSolver.solve`
    (dynamics residual, constraint violation or value). :attr:`INFEASIBLE` is
    reported only when infeasibility is established (for affine constraints,
    confirmed by an LP); a backend's unconfirmed claim is a :attr:`NUMERICAL_ERROR`.
    """

    OPTIMAL = "optimal"
    ACCEPTABLE = "acceptable"
    INACCURATE = "inaccurate"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    #: a CPU- or wall-time limit stopped the solver (IPOPT's ``Maximum_CpuTime_Exceeded``,
    #: OSQP's ``run time limit reached``)
    TIME_LIMIT = "time_limit"
    NUMERICAL_ERROR = "numerical_error"
    SOLVER_ERROR = "solver_error"

    @property
    def success(self) -> bool:
        return self is Status.OPTIMAL

    @classmethod
    def from_code(cls, table: dict, code: object) -> Status:
        """Look up a backend's status code; unknown or malformed codes are solver errors."""
        try:
            key = code if isinstance(code, str) else int(code)  # type: ignore[call-overload]
        except (TypeError, ValueError):
            return cls.SOLVER_ERROR
        return table.get(key, cls.SOLVER_ERROR)


class PenaltyCheck(enum.Enum):
    """What the multipliers of one solve say about its soft rows.

    ``EXACT``: every slack is zero and every softened row's multiplier is below the
    penalty, so the solution is the hard problem's. ``RELAXED``: a slack is positive and
    the hard problem is infeasible at this state (an LP says so), so the solution is the
    least violation. ``TOO_SMALL``: a slack is positive (or a multiplier reaches the
    penalty) although the hard problem is feasible: raise the penalty. ``UNKNOWN``: a
    slack is positive and the problem is not linear with affine sets, so no LP decides
    its hard feasibility. ``HARD``: the problem has no soft set.
    """

    HARD = "hard"
    EXACT = "exact"
    RELAXED = "relaxed"
    TOO_SMALL = "penalty too small"
    UNKNOWN = "relaxed (hard feasibility unknown)"


@dataclass(frozen=True)
class Multipliers:
    """Lagrange multipliers of a solution in the stage-wise layout.

    The layout is :class:`~hcmpc.transcription.layout.StageLayout`'s: with the
    Lagrangian ``sum l_k + sum pi_k'(f(x_k, u_k) - x_{k+1}) + sum mu_k' c_k +
    sum nu_k' z_k``,

    Attributes
    ----------
    dynamics : ndarray, shape (N, nx)
        ``pi_k``, multiplier of ``x_{k+1} = f(x_k, u_k)``.
    rows : tuple of ndarray
        ``mu_k >= 0`` of the path rows ``c_k <= 0`` of each stage ``k = 0 .. N``.
    states : ndarray, shape (N+1, nx)
        Bound multipliers of ``x_k``: positive at an active upper bound,
        negative at an active lower bound (row 0 unused: ``x_0`` is fixed).
    inputs : ndarray, shape (N, nu)
        Bound multipliers of ``u_k`` (same signs).
    """

    dynamics: np.ndarray
    rows: tuple[np.ndarray, ...]
    states: np.ndarray
    inputs: np.ndarray

    def shifted(self) -> Multipliers:
        """The multipliers one stage on (the closed loop's warm start): stage ``k`` takes
        stage ``k + 1``'s, the last stage repeats its predecessor's."""
        rows = (*self.rows[1:], self.rows[-1])
        return Multipliers(np.vstack([self.dynamics[1:], self.dynamics[-1:]]), rows,
                           np.vstack([self.states[1:], self.states[-1:]]),
                           np.vstack([self.inputs[1:], self.inputs[-1:]]))


@dataclass(frozen=True)
class Solution:
    """Optimal open-loop solution of one problem at one initial state.

    Attributes
    ----------
    status : Status
    success : bool
    value : float
        Optimal value ``V``: the sum of the stage costs of the returned
        trajectory (eq:VN_Ntilde), checked against the backend's own objective;
        NaN only when ``success`` is False.
    inputs : ndarray, shape (N, nu)
        ``u*(0|x) .. u*(N-1|x)``.
    states : ndarray, shape (N+1, nx)
        ``x*(0|x) = x .. x*(N|x)``: the solver's own predicted states
        (multiple-shooting variables, or the QP's well-conditioned prediction
        maps), never an open-loop re-simulation of the inputs (except for the
        approximate ``rti`` backend, which says so).
    stage_costs : ndarray, shape (N,)
        ``l(x*(n|x), u*(n|x))``, ``n = 0 .. N-1``.
    solve_time : float
        Wall time of the backend call in seconds.
    iterations : int
    raw_status : str
        The backend's own status code or message (always set).
    problem : str
        Which problem was solved.
    x0 : ndarray
        The initial state.
    active_set : ndarray of bool or None
        Active inequality rows at the solution (QP backends; the row order is
        the backend's, see :mod:`hcmpc.solvers.recall`).
    message : str
        Human-readable explanation, in particular on failure.
    multipliers : Multipliers or None
        Lagrange multipliers at the solution (backends that report them, such
        as ``sqp``); a warm start's multipliers start the dual iterate.
    slack_max : float
        Largest slack of a soft set's row (``max(0, g(x_{j-1}, x_j))`` of the returned
        trajectory; 0 for a problem without soft sets, :mod:`hcmpc.sets.soft`).
    soft_dual_max : float
        Largest multiplier of a softened row (what the exact penalty must exceed).
    penalty_check : PenaltyCheck
        What that multiplier and the slacks say: the hard solution (``EXACT``), the least
        violation of an infeasible hard problem (``RELAXED``), or a penalty too small.
    """

    status: Status
    value: float
    inputs: np.ndarray
    states: np.ndarray
    stage_costs: np.ndarray
    solve_time: float
    iterations: int
    raw_status: str
    problem: str
    x0: np.ndarray
    active_set: np.ndarray | None = None
    message: str = ""
    multipliers: Multipliers | None = None
    slack_max: float = 0.0
    soft_dual_max: float = 0.0
    penalty_check: PenaltyCheck = PenaltyCheck.HARD
    success: bool = field(init=False)

    def __post_init__(self) -> None:
        success = self.status is Status.OPTIMAL
        object.__setattr__(self, "success", success)
        # a sum is NaN or inf when an entry is (or, beyond 1e300, when entries are huge)
        if success and not (math.isfinite(self.value) and math.isfinite(self.states.sum())
                            and math.isfinite(self.inputs.sum())):
            raise NonFiniteValueError(
                f"{self.problem}: the backend reported success but the value or trajectory is "
                "not finite")

    @property
    def first_input(self) -> np.ndarray:
        """``u*(0|x)``, the MPC feedback ``mu(x)`` of eq:closed-loop-control."""
        return self.inputs[0]

    @property
    def horizon(self) -> int:
        return int(self.inputs.shape[0])

    def state(self, n: int) -> np.ndarray:
        """Predicted state ``x*(n|x)``."""
        return self.states[n]
