"""hcmpc: heterogeneously constrained MPC with closed-loop performance certificates.

Implements "Model Predictive Control with Multiple Constraint Horizons"
(do Nascimento, Wang, Papachristodoulou, Margellos): the HC-MPC problem
eq:VN_Ntilde, the auxiliary UC-MPC problem eq:VN, and the certificates of
Sections III-V.
"""

from hcmpc.closed_loop import ClosedLoopResult, simulate
from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import (
    BackendUnavailableError,
    ConfigError,
    HCMPCError,
    InfeasibleError,
    SolverError,
)
from hcmpc.export import export  # the function: import the rest from the hcmpc.export module
from hcmpc.models import (
    ContinuousDynamics,
    GeneralCost,
    LinearDynamics,
    NonlinearDynamics,
    QuadraticCost,
)
from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.sets import (
    Box,
    CBFConstraint,
    ConstraintSchedule,
    Intersection,
    InvariantSetOptions,
    InvariantSetResult,
    KeepOutBall,
    NonlinearConstraint,
    NormBound,
    Polytope,
    Segment,
    SoftSet,
    control_invariant_set,
    hc_schedule,
    uc_schedule,
)
from hcmpc.solution import PenaltyCheck, Solution, Status
from hcmpc.solvers import backend_names, build_solver
from hcmpc.sweep import sweep  # the function: import the rest from the hcmpc.sweep module

from hcmpc._version import __version__  # noqa: E402

__all__ = [
    "HCMPC",
    "MPC",
    "BackendUnavailableError",
    "Box",
    "CBFConstraint",
    "ClosedLoopResult",
    "ConfigError",
    "ConstraintSchedule",
    "ContinuousDynamics",
    "GeneralCost",
    "HCMPCError",
    "HCMPCProblem",
    "InfeasibleError",
    "Intersection",
    "InvariantSetOptions",
    "InvariantSetResult",
    "KeepOutBall",
    "LinearDynamics",
    "NonlinearConstraint",
    "NonlinearDynamics",
    "NormBound",
    "OptimalControlProblem",
    "Polytope",
    "QuadraticCost",
    "PenaltyCheck",
    "Segment",
    "SoftSet",
    "Solution",
    "SolverError",
    "Status",
    "backend_names",
    "build_solver",
    "control_invariant_set",
    "export",
    "hc_schedule",
    "simulate",
    "sweep",
    "uc_schedule",
]
