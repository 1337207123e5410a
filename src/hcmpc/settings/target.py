"""The setpoint and the input-rate penalty of a run, declared once (:mod:`hcmpc.fields`).

:class:`TargetSettings` is the ``[target]`` table (the steady state the closed
loop regulates to) and :class:`InputRateSettings` the two ``[cost]`` keys of
the input-rate penalty (do-mpc's ``set_rterm``). Both describe the problem,
not how it is run: they enter the problem's hash with the model
(:meth:`hcmpc.runspec.RunSpec.problem_digest`). What they do is in
:mod:`hcmpc.tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.fields import Settings, setting
from hcmpc.settings.run import _state as _array  # a vector of numbers, as [simulation] x0

#: commands that take the setpoint flags
COMMANDS = ("simulate", "certify", "config")


@dataclass(frozen=True, kw_only=True)
class SetpointSwitch(Settings):
    """One ``[[target.switch]]``: from closed-loop step ``step`` on, regulate to ``x``.

    Attributes
    ----------
    step : int >= 1
        The closed-loop step at which the target changes (later switches at later steps).
    x : tuple of float
        The new target state, one entry per state (checked as ``[target] x``).
    u : tuple of float, optional
        Its steady input (``None``: computed, as for ``[target] u``).
    """

    TABLE = "target.switch"

    step: int = setting(None, "the closed-loop step at which the target changes", kind="int",
                        ge=1, nullable=False, unset="required")
    x: tuple[float, ...] = setting(None, "the target state from that step on", kind="floats",
                                   nullable=False, unset="required")
    u: tuple[float, ...] | None = setting(None, "its steady input", kind="floats",
                                          unset="computed from x")


def _switches(name: str, value: object) -> tuple[SetpointSwitch, ...]:
    """``[[target.switch]]``: tables (or :class:`SetpointSwitch`), at increasing steps."""
    from hcmpc._validate import describe
    from hcmpc.exceptions import ConfigError

    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
        raise ConfigError(name, f"expected an array of tables ([[target.switch]] step = ..., "
                                f"x = [...]), got {describe(value)}")
    out: list[SetpointSwitch] = []
    for i, item in enumerate(value):  # type: ignore[attr-defined]
        where = f"{name}[{i}]"
        if not isinstance(item, SetpointSwitch):
            if not isinstance(item, dict):
                raise ConfigError(where, f"expected a table, got {describe(item)}")
            item = SetpointSwitch.from_table(item, path=where)
        if out and item.step <= out[-1].step:
            raise ConfigError(f"{where}.step", f"expected a step after {out[-1].step} (the "
                                               f"switches in order), got {item.step}")
        out.append(item)
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class TargetSettings(Settings):
    """The ``[target]`` table: the setpoint the closed loop regulates to.

    Attributes
    ----------
    x : ndarray, optional
        Target state ``x_s``, one entry per state. Its steady input ``u_s``
        solves ``f(x_s, u_s) = x_s`` (linear: ``(A - I) x_s + B u_s = 0``, the
        least-norm ``u_s`` when it is not unique); ``x_s`` must lie in the
        interior of ``X1`` and ``u_s`` in ``U``. Controller, closed loop,
        certificates and invariant sets then work in the shifted coordinates
        ``x - x_s``, ``u - u_s`` (see *Setpoints*). ``None``: the origin.
    u : ndarray, optional
        Steady input ``u_s``, one entry per input, instead of the computed one
        (checked: ``(x_s, u_s)`` must be an equilibrium).
    switch : array of tables
        ``[[target.switch]]``: a piecewise-constant setpoint schedule for
        ``hcmpc simulate``, each entry a ``step`` and a new target ``x`` (and
        ``u``); the loop switches targets there and the certificate is made
        again for each segment (:func:`hcmpc.tracking.simulate_schedule`).
        ``[]``: one target for the whole run.
    """

    TABLE = "target"

    x: np.ndarray | None = setting(None, "target state x_s: the closed loop regulates "
                                   "x - x_s to 0", kind="floats", check=_array,
                                   unset="none, the origin", flag="--target", metavar="a,b,...",
                                   commands=COMMANDS)
    u: np.ndarray | None = setting(None, "steady input u_s of the target (checked: f(x_s, u_s) "
                                   "= x_s)", kind="floats", check=_array,
                                   unset="computed from x", flag="--target-u", metavar="a,...",
                                   commands=COMMANDS)
    switch: tuple[SetpointSwitch, ...] = setting((), "later targets: [[target.switch]] step, "
                                                 "x (and u)", kind="object", parse=_switches)

    @property
    def given(self) -> bool:
        """Whether a target is set (``x`` or ``u``)."""
        return self.x is not None or self.u is not None


@dataclass(frozen=True, kw_only=True)
class InputRateSettings(Settings):
    """The input-rate keys of ``[cost]``: ``(u_k - u_{k-1})' S (u_k - u_{k-1})``.

    Attributes
    ----------
    S : ndarray, optional
        Input-rate weights, one per input (the diagonal of ``S``, as do-mpc's
        ``set_rterm``), each ``>= 0``. The state is augmented with the previous
        input, ``z = (x, u_{k-1})``: every certificate then applies to the
        augmented system (see *Setpoints*). ``None``: no input-rate term.
    u_prev : ndarray, optional
        The input ``u_{-1}`` before the first closed-loop step, one per input
        (read by the ``S`` term only; ``None``: zeros).
    """

    TABLE = "cost"

    S: np.ndarray | None = setting(None, "input-rate weights, one per input (the diagonal of "
                                   "S; do-mpc's set_rterm)", kind="floats", ge=0.0,
                                   check=_array, unset="none, no input-rate term", flag="")
    u_prev: np.ndarray | None = setting(None, "the input before the first closed-loop step "
                                        "(read by the S term)", kind="floats", check=_array,
                                        unset="zeros", metavar="a,...", commands=COMMANDS)
