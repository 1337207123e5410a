"""The closed loop of a problem in shifted or augmented coordinates, in true coordinates."""

from __future__ import annotations

from typing import Any

from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC
from hcmpc.interrupts import Interrupted
from hcmpc.trajectory import ClosedLoopResult


def simulate_tracking(controller: HCMPC, x0: Any, steps: int, *, u_prev: Any = None,
                      **kwargs: Any) -> ClosedLoopResult:
    """:func:`~hcmpc.closed_loop.simulate` from the true state ``x0``, in true coordinates.

    Parameters
    ----------
    controller : HCMPC
        Of a problem made by :func:`~hcmpc.tracking.track` and/or
        :func:`~hcmpc.tracking.with_input_rate` (a problem in model
        coordinates runs unchanged).
    x0 : array_like
        The true initial state.
    steps : int
    u_prev : array_like, optional
        The input before the first step (input-rate term; default zeros).
    **kwargs
        The keywords of :func:`~hcmpc.closed_loop.simulate`; a ``plant`` model is one of
        the problem's coordinates (write a plant of the true state with
        :meth:`~hcmpc.tracking.Coordinates.plant_in`); ``disturbance`` and ``measurement``
        are additive, the same in both.

    Raises
    ------
    Interrupted
        As :func:`~hcmpc.closed_loop.simulate`, its ``partial`` in true coordinates.

    Returns
    -------
    ClosedLoopResult
        True states and inputs; ``J``, values and ``converged_step`` are those of
        the deviations: the run converged when ``||x_k - x_s|| <= tol`` (and,
        with an input rate, ``||u_{k-1} - u_s||`` too).
    """
    coords = controller.problem.coordinates
    if coords is None:
        return simulate(controller, x0, steps, **kwargs)
    try:
        res = simulate(controller, coords.state_in(x0, u_prev), steps, **kwargs)
    except Interrupted as stop:  # the partial result in true coordinates too
        if isinstance(stop.partial, ClosedLoopResult):
            stop.partial = coords.true_result(stop.partial)
        raise
    return coords.true_result(res)
