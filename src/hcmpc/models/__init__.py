"""Dynamics and stage costs."""

from hcmpc.models.costs import GeneralCost, QuadraticCost, StageCost
from hcmpc.models.dynamics import ContinuousDynamics, Dynamics, LinearDynamics, NonlinearDynamics

__all__ = [
    "ContinuousDynamics",
    "Dynamics",
    "GeneralCost",
    "LinearDynamics",
    "NonlinearDynamics",
    "QuadraticCost",
    "StageCost",
]
