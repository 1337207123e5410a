"""``[target]`` and the input-rate keys of ``[cost]``: the problem in tracking coordinates.

The loader builds the problem in the model's coordinates first; :func:`tracked`
then writes it about the target's steady state and/or augments it with the
previous input (:mod:`hcmpc.tracking`), and maps ``[simulation] x0`` into the
same coordinates, so that every command (simulate, certify, sweep, export)
runs the shifted problem unchanged. ``hcmpc simulate`` maps its results back
(:meth:`hcmpc.tracking.Coordinates.true_result`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from hcmpc.config import schema
from hcmpc.config._fields import Table, fields_as
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem
from hcmpc.settings import SimulationSettings
from hcmpc.settings.target import InputRateSettings, TargetSettings
from hcmpc.tracking import steady_state, track, with_input_rate

if TYPE_CHECKING:
    from hcmpc.config._loader import Config

RATE_KEYS = InputRateSettings.toml_keys()


def tracked_config(cfg: Config) -> Config:
    """``cfg`` with its problem about the target and with the input rate (:func:`tracked`), and
    its ``[plant]`` in the same coordinates (a disturbance and measurement noise are additive:
    the same in shifted coordinates)."""
    root = Table(cfg.run.config_data or {}, "")
    problem, simulation = tracked(root, cfg.problem, cfg.simulation)
    if problem is cfg.problem:
        return cfg
    coords = problem.coordinates
    assert coords is not None
    if coords.augmented and (cfg.run.disturbance.distribution or cfg.run.measurement.std):
        raise ConfigError("cost.S", "an input-rate term with a [disturbance] or [measurement] "
                                    "is not supported yet (the augmented state holds the "
                                    "previous input, which is neither disturbed nor measured)")
    run = cfg.run.replace(problem=problem, simulation=simulation)
    plant = None if cfg.plant is None else coords.plant_in(cfg.plant)
    return dataclasses.replace(cfg, run=run, ocp=problem.hc(), plant=plant)


def tracking_settings(root: Table) -> tuple[TargetSettings, InputRateSettings]:
    """The ``[target]`` table and the input-rate keys of ``[cost]``."""
    t = root.table("target", schema.keys("target"))
    target = TargetSettings.from_table(None if t is None else t.data)
    cost = root.table("cost")
    data = {} if cost is None else {k: v for k, v in cost.data.items() if k in RATE_KEYS}
    rate = InputRateSettings.from_table(data)
    if rate.u_prev is not None and rate.S is None:
        raise ConfigError("cost.u_prev", "the previous input is read by the input-rate term "
                                         "only: give cost.S too (or leave u_prev out)")
    return target, rate


def tracked(root: Table, problem: HCMPCProblem | None, simulation: SimulationSettings
            ) -> tuple[HCMPCProblem | None, SimulationSettings]:
    """The problem about the target and with the input rate, and ``x0`` in its coordinates.

    ``problem`` is ``None`` for a K-segment ``[[schedule]]``, which takes neither (yet).
    """
    target, rate = tracking_settings(root)
    if problem is None:
        if target.given or target.switch:
            raise ConfigError("target", "a setpoint needs the two-horizon form ([horizon] N, "
                                        "Ntilde); this config uses a K-segment [[schedule]]")
        if rate.S is not None:
            raise ConfigError("cost.S", "an input-rate term needs the two-horizon form "
                                        "([horizon] N, Ntilde); this config uses a K-segment "
                                        "[[schedule]]")
        return problem, simulation
    for i, later in enumerate(target.switch):  # every target of a schedule checked now
        with fields_as({"target.x": f"target.switch[{i}].x", "target.u": f"target.switch[{i}].u"}):
            steady_state(problem.dynamics, problem.inputs, problem.X1, later.x, later.u)
    if target.given:
        if target.x is None:
            raise ConfigError("target.x", "a steady input needs its target state: give "
                                          "target.x too")
        problem = track(problem, target.x, target.u)
    if rate.S is not None:
        if rate.S.size != problem.nu:
            raise ConfigError("cost.S", f"expected {problem.nu} weights (one per input), got "
                                        f"{rate.S.size}")
        problem = with_input_rate(problem, rate.S)
    coords = problem.coordinates
    if coords is None or simulation.x0 is None:
        return problem, simulation
    return problem, simulation.replace(x0=coords.state_in(simulation.x0, rate.u_prev))
