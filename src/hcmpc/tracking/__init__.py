"""Setpoints and the input-rate penalty: problems in shifted (and augmented) coordinates.

``track(problem, x=[0.5, 0.0])`` writes an HC-MPC problem about the steady
state of a target (:func:`steady_state`: computed, checked against ``X1`` and
``U``); ``with_input_rate(problem, S)`` adds ``(u_k - u_{k-1})' S (u_k -
u_{k-1})``. :func:`simulate_tracking` runs the closed loop from a true state
and returns true states and inputs; :func:`simulate_schedule` switches targets
at given steps, with the certificate made again for each segment. Configurations say the same with
``[target] x = [...]`` and ``[cost] S = [...]`` (:mod:`hcmpc.settings.target`).
"""

from hcmpc.tracking.coordinates import (Coordinates, coordinates_dict, coordinates_of, track,
                                        with_input_rate)
from hcmpc.tracking.loop import simulate_tracking
from hcmpc.tracking.schedule import ScheduleRun, SegmentRun, simulate_schedule
from hcmpc.tracking.steady import SteadyState, steady_state

__all__ = ["Coordinates", "ScheduleRun", "SegmentRun", "SteadyState", "coordinates_dict",
           "coordinates_of", "simulate_schedule", "simulate_tracking",
           "steady_state", "track", "with_input_rate"]
