"""What the field features of issue 27 cost per closed-loop step, side by side in one process.

    OMP_NUM_THREADS=1 taskset -c 1 python benchmarks/field.py [--repeat 3] [--steps 120] [--doc]
    python benchmarks/field.py --from-json --doc      # re-render the stored results

The mass-spring-damper of ``examples/mass_spring_damper.toml`` (N = 10, Ntilde = 4) from its
x0, ``--steps`` steps of its closed loop (``stop_at_convergence`` off, so every variant runs
the same number of steps), each variant a controller built once:

* per backend (``daqp``, ``osqp``, ``ipopt``): the hard problem, ``X2`` soft, and ``X1`` and
  ``X2`` soft (:class:`hcmpc.SoftSet`, the default penalty); from x0 inside X1 the soft
  problems give the hard inputs, so the steps time the same loop;
* on ``daqp``: the loop about the origin against the loop about the target ``x = [0.5, 0]``
  (:func:`hcmpc.tracking.track`), and the nominal loop against one with a plant, a seeded
  uniform disturbance and measurement noise (the configuration of
  ``examples/mass_spring_damper_field.toml``).

The variants of a group are interleaved repeat by repeat; per variant the median and max of
the step wall time (shift + solve call, :attr:`ClosedLoopResult.step_times`, step 0 left out)
and the median solver time, in milliseconds, with the ratio to the group's first variant.
The load average and the BLAS pools' threads are recorded. Results go to
``benchmarks/results/field.json``; ``--doc`` also rewrites the section "Field features
(issue 27)" of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import dataclasses
import gc
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "field.json"
HEADING = "## Field features (issue 27): soft sets, setpoints, disturbed loops"
BACKENDS = ("daqp", "osqp", "ipopt")


def _variants() -> dict[str, dict[str, tuple]]:
    """Group -> variant -> (controller, simulate keywords, x0)."""
    from hcmpc import HCMPC, SoftSet
    from hcmpc.config import load_config
    from hcmpc.tracking import track

    cfg = load_config(ROOT / "examples" / "mass_spring_damper.toml")
    field = load_config(ROOT / "examples" / "mass_spring_damper_field.toml")
    problem, x0 = cfg.problem, np.asarray(cfg.simulation.x0, dtype=float)
    soft = SoftSet(soft=True)
    groups: dict[str, dict[str, tuple]] = {}
    for backend in BACKENDS:
        groups[f"soft sets, {backend}"] = {
            "hard": (HCMPC(problem, backend=backend), {}, x0),
            "X2 soft": (HCMPC(dataclasses.replace(problem, soft_X2=soft), backend=backend), {},
                        x0),
            "X1 and X2 soft": (HCMPC(dataclasses.replace(problem, soft_X1=soft, soft_X2=soft),
                                     backend=backend), {}, x0)}
    tracking = track(problem, x=[0.5, 0.0])
    groups["setpoint, daqp"] = {
        "origin": (HCMPC(problem), {}, x0),
        "target x = [0.5, 0]": (HCMPC(tracking), {}, tracking.coordinates.state_in(x0))}
    groups["plant, disturbance and noise, daqp"] = {
        "nominal": (HCMPC(problem), {}, x0),
        "plant + disturbance + noise": (HCMPC(problem), field.loop(), x0)}
    return groups


def _time(variants: dict[str, tuple], steps: int, repeat: int) -> dict[str, dict]:
    from hcmpc import simulate

    walls: dict[str, list[float]] = {v: [] for v in variants}
    solves: dict[str, list[float]] = {v: [] for v in variants}
    names = list(variants)
    for name in names:  # warm-up: kernels, caches
        mpc, kw, x0 = variants[name]
        simulate(mpc, x0, 5, stop_at_convergence=False, **kw)
    for r in range(repeat):
        for i in range(len(names)):
            name = names[(r + i) % len(names)]
            mpc, kw, x0 = variants[name]
            gc.disable()
            try:
                res = simulate(mpc, x0, steps, stop_at_convergence=False, **kw)
            finally:
                gc.enable()
            if res.status != "completed":
                raise RuntimeError(f"{name}: {res.status}: {res.message}")
            walls[name] += list(1e3 * res.step_times[1:])
            solves[name] += list(1e3 * res.solve_times[1:])
    first = float(np.median(walls[names[0]]))
    return {name: {"median_step_ms": float(np.median(walls[name])),
                   "max_step_ms": float(np.max(walls[name])),
                   "median_solve_ms": float(np.median(solves[name])),
                   "ratio": float(np.median(walls[name])) / first} for name in names}


def run(steps: int, repeat: int) -> dict:
    from run_all import run_record

    load_before = list(os.getloadavg())
    groups = {group: _time(variants, steps, repeat) for group, variants in _variants().items()}
    return {"steps": steps, "repeat": repeat, "groups": groups,
            **run_record(load_before)}


def section(r: dict) -> str:
    """The Markdown section of ``docs/benchmarks.md`` for the result ``r``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import run_conditions

    lines = [HEADING, "",
             (run_conditions(r, "field", "the ratios within a group") + " The "
              f"mass-spring-damper (N = 10, Ntilde = 4), {r['steps']} closed-loop steps from "
              f"its x0, {r['repeat']} repeats interleaved and pooled, step 0 left out (ms):"),
             "", "| group | variant | median step | max step | median solve | step ratio |",
             "|---|---|---:|---:|---:|---:|"]
    for group, variants in r["groups"].items():
        for name, v in variants.items():
            lines.append(f"| {group} | {name} | {v['median_step_ms']:.3f} | "
                         f"{v['max_step_ms']:.3f} | {v['median_solve_ms']:.3f} | "
                         f"{v['ratio']:.2f} |")
    lines += ["", ("A soft set adds one slack per row and predicted state (the QP grows by "
                   "those variables and their bounds): the ratio is what a soft set costs when "
                   "nothing is relaxed. The hard DAQP solver reuses the previous step's active "
                   "set, the soft one does not; OSQP polishes soft solutions so that they are "
                   "exact. The setpoint is the same QP with shifted bounds; the disturbed loop "
                   "adds the plant's step and two draws per step."), ""]
    return "\n".join(lines)


def main() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import section_main

    section_main(__doc__.splitlines()[0], RESULTS, HEADING, run, section, {"steps": 120, "repeat": 3})


if __name__ == "__main__":
    main()
