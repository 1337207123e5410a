"""Exported C step against the Python closed-loop step and DAQP's own solve, in one run.

    taskset -c 1 /work/venv/bin/python benchmarks/export.py [--steps 100] [--repeat 5]

For the double integrator of Section VI-B (``N = 20, 60, 100``, ``Ntilde = N / 2``)
and the scalar example (``N = 5, Ntilde = 3``) the controller is exported with
:func:`hcmpc.export` (verified from the example's ``x0``) and three things are
timed at the states of the Python closed loop from ``x0``:

* ``python step``: :meth:`HCMPC.solve` with the shifted previous solution as warm
  start (``shift + solve``, the ``hcmpc-daqp`` row of ``hcmpc bench``);
* ``daqp solve``: one ``daqp.solve`` call on the same condensed QP at that state
  (``F x`` and ``w + S x`` prepared outside the timed call): the raw solver;
* ``python step (export-c)``: the same Python step with the opt-in ``export-c`` backend
  (the exported library through ``ctypes`` in place of DAQP, the solution check kept);
* ``C step (ctypes)``: ``hcmpc_step`` of the exported library through ``ctypes``;
* ``C step (in C)``: ``hcmpc_step`` timed inside C with ``clock_gettime`` by a
  small harness compiled with the export's sources (no Python at all).

``time.perf_counter`` per call, gc paused, step 0 left out, the methods
interleaved repeat by repeat; medians in microseconds. Results go to
``benchmarks/results/export.json``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "export.json"

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "hcmpc_controller.h"
#include "states.h"
#ifndef BENCH_REPEAT_START
#define BENCH_REPEAT_START
#endif
int main(void) {
    double u[HCMPC_NU];
    hcmpc_info info;
    for (int r = 0; r < REPEAT; ++r) {
        BENCH_REPEAT_START
        for (int k = 0; k < NSTATES; ++k) {
            struct timespec a, b;
            clock_gettime(CLOCK_MONOTONIC, &a);
            hcmpc_step(STATES[k], u, &info);
            clock_gettime(CLOCK_MONOTONIC, &b);
            printf("%d %.1f\n", info.status, (b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec));
        }
    }
    return 0;
}
"""


def _cases():
    from hcmpc.examples import double_integrator as di
    from hcmpc.examples import scalar

    for N in (20, 60, 100):
        yield f"double integrator N={N}", di.problem(N, N // 2), di.X0.copy()
    yield "scalar N=5", scalar.problem(5, 3), np.array([5.0])


def _in_c(folder: Path, states: np.ndarray, repeat: int, start: str = "",
          sources: tuple[str, ...] = ("hcmpc_controller.c", "hcmpc_ldp.c")) -> list[float]:
    """Per-call microseconds of ``hcmpc_step`` timed in C over ``states``, ``repeat`` times.

    ``start``: C run before each repeat (``hcmpc_reset();``); ``sources``: the export's C files.
    """
    from hcmpc.export.csource import CFLAGS
    from hcmpc.compilation import find_compiler

    rows = ",\n".join("{" + ", ".join(f"{v:.17g}" for v in x) + "}" for x in states)
    (folder / "states.h").write_text(
        f"#define NSTATES {len(states)}\n#define REPEAT {repeat}\n"
        f"#define BENCH_REPEAT_START {start}\n"
        f"static const double STATES[{len(states)}][HCMPC_NX] = {{\n{rows}\n}};\n")
    (folder / "bench_main.c").write_text(HARNESS)
    exe = folder / "bench"
    subprocess.run([find_compiler(), *CFLAGS, "-o", str(exe), str(folder / "bench_main.c"),
                    *(str(folder / name) for name in sources), "-lm"],
                   check=True, capture_output=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    status = [int(s) for s in out[0::2]]
    if any(status):
        raise RuntimeError(f"a benchmark step failed in C (statuses {set(status)})")
    return [float(t) / 1e3 for t in out[1::2]]


def _case(name, family, x0, steps: int, repeat: int, folder: Path) -> dict:
    import daqp

    import hcmpc
    from hcmpc.closed_loop import shift

    mpc = hcmpc.HCMPC(family)
    result = hcmpc.export(mpc, folder, states=[x0], steps=steps)
    lib = result.load()
    solver = mpc.solver
    qp = solver.qp
    plant = family.dynamics
    exported = hcmpc.HCMPC(family, backend="export-c").solver
    times: dict[str, list[float]] = {"python step": [], "daqp solve": [], "C step (ctypes)": [],
                                     "python step (export-c)": []}
    states: list[np.ndarray] = []
    for r in range(repeat):
        order = [(r + i) % 4 for i in range(4)]
        for which in order:
            gc.disable()
            try:
                if which in (0, 3):
                    built = solver if which == 0 else exported
                    key = "python step" if which == 0 else "python step (export-c)"
                    x, prev = x0.copy(), None
                    seen = []
                    for k in range(steps):
                        start = time.perf_counter()
                        warm = None if prev is None else shift(prev, plant.step)
                        prev = built.solve(x, warm_start=warm)
                        if k:
                            times[key].append(time.perf_counter() - start)
                        seen.append(x)
                        x = plant.step(x, prev.first_input)
                    states = states or seen
                elif which == 1 and states:
                    for x in states[1:]:
                        f = qp.F @ x
                        solver._bupper[solver._n_simple:] = qp.w + qp.S @ x
                        start = time.perf_counter()
                        daqp.solve(qp.H, f, solver._A, solver._bupper, solver._blower,
                                   solver._sense, **solver.settings)
                        times["daqp solve"].append(time.perf_counter() - start)
                elif which == 2 and states:
                    for x in states[1:]:
                        start = time.perf_counter()
                        code = lib.raw_step(x)
                        times["C step (ctypes)"].append(time.perf_counter() - start)
                        if code:
                            raise RuntimeError(f"C step failed with status {code}")
            finally:
                gc.enable()
    in_c = _in_c(folder, np.array(states[1:]), repeat)
    med = {k: float(np.median(v)) * 1e6 for k, v in times.items()}
    med["C step (in C)"] = float(np.median(in_c))
    return {"case": name, "n_var": result.data.nz, "rows": result.data.m, "steps": steps,
            "repeat": repeat, "median_us": med,
            "p95_us": {**{k: float(np.percentile(v, 95)) * 1e6 for k, v in times.items()},
                       "C step (in C)": float(np.percentile(in_c, 95))},
            "ratio_c_to_daqp": med["C step (in C)"] / med["daqp solve"],
            "ratio_ctypes_to_daqp": med["C step (ctypes)"] / med["daqp solve"],
            "ratio_python_to_daqp": med["python step"] / med["daqp solve"],
            "ratio_python_export_c_to_daqp": med["python step (export-c)"] / med["daqp solve"],
            "verification_input_error": result.verification.input_error,
            "verified": result.passed}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rows = []
    load_before = list(os.getloadavg())
    with tempfile.TemporaryDirectory(prefix="hcmpc-export-bench-") as tmp:
        for i, (name, family, x0) in enumerate(_cases()):
            rows.append(_case(name, family, x0, args.steps, args.repeat, Path(tmp) / str(i)))
            r = rows[-1]
            print(f"{name}: " + ", ".join(f"{k} {v:.1f} us" for k, v in r["median_us"].items())
                  + f"; C/daqp {r['ratio_c_to_daqp']:.2f}, python/daqp "
                  f"{r['ratio_python_to_daqp']:.2f}, python (export-c)/daqp "
                  f"{r['ratio_python_export_c_to_daqp']:.2f}", flush=True)
    payload = {"machine": {"cpu": platform.processor() or platform.machine(),
                           "python": platform.python_version(),
                           "load_before": load_before,
                           "load_after": list(os.getloadavg())},
               "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "rows": rows}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
