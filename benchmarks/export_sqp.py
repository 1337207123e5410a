"""Exported nonlinear (SQP) quadrotor step against the Python ``sqp`` step and its raw kernel, one run.

    OMP_NUM_THREADS=1 taskset -c 1 python benchmarks/export_sqp.py [--repeat 5] [--doc]
    python benchmarks/export_sqp.py --from-json --doc      # re-render the stored results

The quadrotor of ``examples/quadrotor.toml`` (N = 17, Ntilde = 2) is exported with
:func:`hcmpc.export` (verified from the config's ``x0``) and its closed loop from
``x0`` (the config's ``[simulation]``: 100 steps, stopped once ``|x| <= 1e-6``) is
timed four ways, the methods interleaved repeat by repeat, step 0 (cold) left out:

* ``python step``: ``shift + solve`` of the Python ``sqp`` backend (``hcmpc-sqp``,
  default options), as in ``hcmpc bench``;
* ``raw kernel (in the Python loop)``: after each of those steps, only the call into the
  compiled SQP library (``hc_sqp_solve``: kernels, QPs, KKT checks) at the same state and
  warm start, the Python warm-start copy left out;
* ``raw kernel (alone)``: the same calls in a pass of their own, one after the other
  through ``ctypes`` as the C step below is called (no Python solve between them);
* ``C step (ctypes)``: the exported ``hcmpc_step`` (its own warm start) through ``ctypes``;
* ``C step (in C)``: ``hcmpc_step`` timed inside C with ``clock_gettime`` by the harness
  of ``benchmarks/export.py`` compiled with the export's sources (no Python at all).

Every method visits the same states (those of the Python loop), so the warm starts
and the iterations are the same. Medians and maxima in microseconds, with the load
average before and after and the BLAS pools' threads. Results go to
``benchmarks/results/export_sqp.json``; ``--doc`` also rewrites the section
"Exported nonlinear controller (issue 28)" of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import gc
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "export_sqp.json"
HEADING = "## Exported nonlinear controller (issue 28)"
METHODS = ("python step", "raw kernel (in the Python loop)", "raw kernel (alone)",
           "C step (ctypes)", "C step (in C)")


def _in_c(folder: Path, states: np.ndarray, repeat: int) -> list[float]:
    """Microseconds of ``hcmpc_step`` timed in C along ``states`` (step 0 of each repeat left
    out), by the harness of ``benchmarks/export.py``."""
    from hcmpc.export.sqp_source import SOURCES

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from export import _in_c as timed

    every = timed(folder, states, repeat, "hcmpc_reset();", SOURCES)
    return [t for i, t in enumerate(every) if i % len(states)]


def _python_loop(mpc, x0, steps, times, raw=None):
    """One closed loop of the Python ``sqp`` backend; its states and the step times."""
    from hcmpc.trajectory import shift

    solver, plant = mpc.solver, mpc.problem.dynamics
    call = solver._dll.hc_sqp_solve
    x, prev, states, warms = x0.copy(), None, [], []
    for k in range(steps):
        start = time.perf_counter()
        warm = None if prev is None else shift(prev, plant.step)
        sol = solver.solve(x, warm_start=warm, check=False)  # as the closed loop calls it
        wall = time.perf_counter() - start
        if not sol.success:
            raise RuntimeError(f"the Python sqp step {k} failed: {sol.message}")
        if raw is not None and k:  # the compiled call alone, at the same warm start
            solver._load(x, warm)
            start = time.perf_counter()
            call(*solver._args)
            raw.append(time.perf_counter() - start)
        if k:
            times.append(wall)
        states.append(x)
        warms.append(warm)
        x = plant.step(x, sol.first_input)
        prev = sol
        if float(np.linalg.norm(x)) <= 1e-6:
            break
    return states, warms


def _raw_alone(solver, states, warms, times):
    """The compiled SQP call alone at each state and warm start (step 0 left out)."""
    call = solver._dll.hc_sqp_solve
    for x, warm in zip(states[1:], warms[1:]):
        solver._load(x, warm)
        start = time.perf_counter()
        call(*solver._args)
        times.append(time.perf_counter() - start)


def run(repeat: int) -> dict:
    from run_all import run_record

    import hcmpc
    from hcmpc.config import load_config

    load_before = list(os.getloadavg())
    cfg = load_config(ROOT / "examples" / "quadrotor.toml")
    x0, steps = np.asarray(cfg.simulation.x0, dtype=float), cfg.simulation.steps
    mpc = hcmpc.HCMPC(cfg.problem, backend="sqp")
    times: dict[str, list[float]] = {m: [] for m in METHODS}
    with tempfile.TemporaryDirectory(prefix="hcmpc-export-sqp-bench-") as tmp:
        folder = Path(tmp) / "quad"
        result = hcmpc.export(mpc, folder, states=[x0], steps=steps)
        lib = result.load()
        # warm-up, and the states (with their warm starts) every method visits
        states, warms = _python_loop(mpc, x0, steps, [])
        for r in range(repeat):
            for which in [(r + i) % 3 for i in range(3)]:
                gc.disable()
                try:
                    if which == 0:
                        _python_loop(mpc, x0, steps, times["python step"],
                                     times["raw kernel (in the Python loop)"])
                    elif which == 1:
                        _raw_alone(mpc.solver, states, warms, times["raw kernel (alone)"])
                    else:
                        lib.reset()
                        for k, x in enumerate(states):
                            start = time.perf_counter()
                            code = lib.raw_step(x)
                            if k:
                                times["C step (ctypes)"].append(time.perf_counter() - start)
                            if code:
                                raise RuntimeError(f"C step {k} failed with status {code}")
                finally:
                    gc.enable()
        in_c = _in_c(folder, np.array(states), repeat)
    us = {m: np.asarray(v) * 1e6 for m, v in times.items() if m != "C step (in C)"}
    us["C step (in C)"] = np.asarray(in_c)
    med = {m: float(np.median(v)) for m, v in us.items()}
    return {"case": f"quadrotor {result.data.problem}", "steps": len(states), "repeat": repeat,
            "median_us": med, "max_us": {m: float(np.max(v)) for m, v in us.items()},
            # the medians under keys without spaces, for the docs' result markers
            "median": {m.replace(" (", "_").replace(")", "").replace(" ", "_"): v
                       for m, v in med.items()},
            "p95_us": {m: float(np.percentile(v, 95)) for m, v in us.items()},
            "ratio_c_to_python_step": med["C step (in C)"] / med["python step"],
            "ratio_ctypes_to_python_step": med["C step (ctypes)"] / med["python step"],
            "ratio_c_to_raw_kernel": med["C step (in C)"] / med["raw kernel (alone)"],
            "ratio_ctypes_to_raw_kernel": med["C step (ctypes)"] / med["raw kernel (alone)"],
            "verified": result.passed,
            "verification_input_error": result.verification.input_error,
            **run_record(load_before)}


def section(r: dict) -> str:
    """The Markdown section of ``docs/benchmarks.md`` for the result ``r``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import run_conditions

    lines = [HEADING, "",
             (run_conditions(r, "export_sqp", "the ratios of one run") + " The quadrotor "
              f"(`examples/quadrotor.toml`) exported with `hcmpc.export` (verified, largest "
              f"input difference {r['verification_input_error']:.1e}) and timed at the "
              f"{r['steps'] - 1} states after step 0 of its closed loop from x0, {r['repeat']} "
              "repeats interleaved and pooled (µs):"), "",
             "| method | median | max | p95 |", "|---|---:|---:|---:|"]
    for name in METHODS:
        lines.append(f"| {name} | {r['median_us'][name]:.1f} | {r['max_us'][name]:.1f} | "
                     f"{r['p95_us'][name]:.1f} |")
    met = r["median_us"]["C step (in C)"] <= r["median_us"]["python step"]
    lines += ["", (f"The exported step's median is {r['ratio_c_to_python_step']:.2f}x the "
                   f"Python `sqp` step's ({r['ratio_ctypes_to_python_step']:.2f}x through "
                   f"ctypes) and {r['ratio_c_to_raw_kernel']:.2f}x the raw compiled kernel's "
                   f"called alone ({r['ratio_ctypes_to_raw_kernel']:.2f}x, both through "
                   "ctypes): "
                   f"the issue's goal (at most the Python step's median) is "
                   f"{'**met**' if met else '**not met**'} in this run. The C step does the "
                   "raw kernel's work (the same SQP, the same iterations) plus its warm-start "
                   "shift (one more evaluation of the dynamics kernel), without HPIPM (never "
                   "used on this loop), built with the export's `-O2` (the backend's cache adds "
                   "`-march=native`); the Python step adds the shift, the warm-start copies and the "
                   "Solution around the same call, and the raw kernel inside the Python loop "
                   "runs with the caches the Python step leaves. Maxima on this shared machine "
                   "are set by single interrupted steps."), ""]
    return "\n".join(lines)


def main() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import section_main

    section_main(__doc__.splitlines()[0], RESULTS, HEADING, run, section, {"repeat": 5})


if __name__ == "__main__":
    main()
