"""``hcmpc simulate`` of a setpoint schedule (``[[target.switch]]``): segments, certificates.

Each segment is the problem written about its target (:mod:`hcmpc.tracking`); its
controller is built with the run's solver settings, and its certificate is made again
with the run's ``[certify]`` options, at the state the segment starts from.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hcmpc.config import Config
from hcmpc.config._fields import Table
from hcmpc.config._target import tracking_settings
from hcmpc.controller import HCMPC
from hcmpc.problem import HCMPCProblem
from hcmpc.trajectory import ClosedLoopResult
from hcmpc.tracking import ScheduleRun, coordinates_of, simulate_schedule


def switches(cfg: Config) -> list[tuple[int, Any, Any]]:
    """``(step, x, u)`` of every target of the run, the first at step 0 (``[]``: no schedule)."""
    target, rate = tracking_settings(Table(cfg.run.config_data or {}, ""))
    if not target.switch:
        return []
    first = target.x if target.x is not None else np.zeros(cfg.ocp.nx - _rate_states(cfg))
    return [(0, first, target.u), *((s.step, s.x, s.u) for s in target.switch)]


def _rate_states(cfg: Config) -> int:
    coords = coordinates_of(cfg.problem)
    return 0 if coords is None or not coords.augmented else coords.nu


def run_schedule(cfg: Config, x0: Any) -> tuple[ClosedLoopResult, list[dict[str, Any]]]:
    """The closed loop of the schedule from the true ``x0``, and one summary per segment."""
    from hcmpc.certificates import certify

    coords = coordinates_of(cfg.problem)
    model = cfg.problem if coords is None or coords.model is None else coords.model
    assert isinstance(model, HCMPCProblem)
    _, rate = tracking_settings(Table(cfg.run.config_data or {}, ""))
    opts, sim = cfg.run.certify_options, cfg.simulation

    def controller(problem: HCMPCProblem) -> HCMPC:
        """The run's controller (backends, solver options) of a segment's problem."""
        built = cfg.run.replace(problem=problem, config_data=None).controller()
        assert isinstance(built, HCMPC)
        return built

    loop = {k: v for k, v in cfg.loop().items() if k != "plant"}  # additive: as they are
    run = simulate_schedule(model, switches(cfg), x0, sim.steps, u_prev=rate.u_prev, S=rate.S,
                            certify=lambda mpc, z: certify(mpc, opts, x0=z),
                            controller=controller, plant=true_plant(cfg, model),
                            tol=sim.tol, warm_start=sim.warm_start,
                            stop_at_convergence=sim.stop_at_convergence, **loop)
    return run.combined(), segments_payload(run)


def true_plant(cfg: Config, model: HCMPCProblem) -> Any:
    """``[plant]`` of the true state (``cfg.plant`` is written in the first target's
    coordinates), or ``None``."""
    from pathlib import Path

    from hcmpc.config._models import parse_plant

    root = Table(cfg.run.config_data or {}, "")
    base = None if cfg.run.base_dir is None else Path(cfg.run.base_dir)
    return parse_plant(root.table("plant"), model.dynamics, base)


def segments_payload(run: ScheduleRun) -> list[dict[str, Any]]:
    """The JSON of every segment: start, target, closed loop and its certificate report."""
    out = []
    for seg in run.segments:
        coords = seg.problem.coordinates
        assert coords is not None
        res = seg.result
        out.append({"start": seg.start, "steps": res.steps, "status": res.status,
                    "x_s": coords.x_s.tolist(), "u_s": coords.u_s.tolist(),
                    "closed_loop_cost": res.closed_loop_cost if res.steps else None,
                    "converged_step": res.converged_step, "residual_norm": res.residual_norm,
                    "coordinates": coords.to_dict(),
                    "certificates": None if seg.report is None else seg.report.to_dict()})
    return out


def segment_lines(segments: list[dict[str, Any]]) -> list[str]:
    """One line per segment for the summary of ``hcmpc simulate``."""
    lines = []
    for seg in segments:
        certs = (seg["certificates"] or {}).get("certificates", {})
        shown = ", ".join(f"{name} {c['status'].split(':')[0]}" for name, c in certs.items()
                          if name in ("alpha_implicit", "omega_implicit"))
        lines.append(f"segment from step {seg['start']:<5} target {seg['x_s']}, u_s "
                     f"{seg['u_s']}: {seg['status']} after {seg['steps']} steps"
                     + (f"; {shown}" if shown else ""))
    return lines
