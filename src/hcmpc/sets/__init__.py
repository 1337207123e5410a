"""State and input constraint sets and the constraint schedule."""

from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.invariant import (
    InvariantPolytope,
    InvariantSetError,
    InvariantSetOptions,
    InvariantSetResult,
    control_invariant_set,
)
from hcmpc.sets.nonlinear import (
    CBFConstraint,
    Intersection,
    KeepOutBall,
    NonlinearConstraint,
    NormBound,
)
from hcmpc.sets.polyhedral import Box, Polytope, polytope_contains
from hcmpc.sets.schedule import ConstraintSchedule, Segment, hc_schedule, uc_schedule
from hcmpc.sets.soft import SoftSet

__all__ = [
    "AffineRows",
    "Box",
    "CBFConstraint",
    "Constraint",
    "ConstraintSchedule",
    "Intersection",
    "InvariantPolytope",
    "InvariantSetError",
    "InvariantSetOptions",
    "InvariantSetResult",
    "KeepOutBall",
    "NonlinearConstraint",
    "NormBound",
    "Polytope",
    "Segment",
    "SoftSet",
    "control_invariant_set",
    "hc_schedule",
    "polytope_contains",
    "uc_schedule",
]
