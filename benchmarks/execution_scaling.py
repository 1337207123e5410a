"""One execution engine (issue 26): the scalar sweep on 1 and 2 local workers, wall and CPU time.

Run: python benchmarks/execution_scaling.py [--repeat R] [--json] [--out FILE]

``hcmpc sweep examples/scalar.toml --N 6:20 --Ntilde 2:10 --mode a-priori --workers K --json``
as a user runs it (a fresh process each time, imports and pool start-up included), for
K = 1 and 2, interleaved (the order alternates between repeats), with no BLAS thread variable
set (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS`` removed from the
environment): the engine limits the BLAS/OpenMP pools itself (threadpoolctl). Each run records
its wall time, the user + system CPU time of the command and its worker processes
(``resource.getrusage(RUSAGE_CHILDREN)``), and the load average before and after. The goals:
2 workers at least 1.5 times as fast as 1, and the serial run's CPU time about its wall time
(one core). The BLAS pools this machine loads, with their default thread counts and the
count inside the engine, are recorded too. Every run must give the same certificates.

The result goes to ``benchmarks/results/execution_scaling.json`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCALAR = ["sweep", str(ROOT / "examples" / "scalar.toml"), "--N", "6:20", "--Ntilde", "2:10",
          "--mode", "a-priori", "--json"]
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _hcmpc(args: list[str]) -> tuple[float, float, dict]:
    """Wall and CPU seconds of ``hcmpc ARGS`` (its worker processes included), its JSON.

    The command's own CPU time is its ``RUSAGE_CHILDREN`` share; the worker processes are
    children of the forkserver, which nobody waits for, so their CPU time is sampled from
    ``/proc`` (psutil) every 0.1 s while they run (the last tenth of a second of each may be
    missed).
    """
    import psutil

    cpu, start = _cpu(), time.perf_counter()
    out_file, err_file = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    proc = subprocess.Popen([sys.executable, "-m", "hcmpc.cli", *args], stdout=out_file,
                            stderr=err_file, text=True, env=_env())  # files: no pipe fills up
    seen: dict[int, float] = {}
    parent = psutil.Process(proc.pid)
    while proc.poll() is None:
        try:
            for child in parent.children(recursive=True):
                with contextlib.suppress(psutil.Error):
                    t = child.cpu_times()
                    seen[child.pid] = max(seen.get(child.pid, 0.0), t.user + t.system)
        except psutil.Error:
            pass
        time.sleep(0.1)
    out_file.seek(0)
    err_file.seek(0)
    out, err = out_file.read(), err_file.read()
    wall, cpu = time.perf_counter() - start, _cpu() - cpu + sum(seen.values())
    if proc.returncode != 0:
        raise SystemExit(f"hcmpc {' '.join(args)} failed ({proc.returncode}):\n{err}")
    return wall, cpu, json.loads(out)


def _certificates(data: dict) -> list:
    return [(p["N"], p["Ntilde"], p["status"], p["alpha_implicit"], p["omega_implicit"],
             p["alpha_rdp"], p["alpha_lcss"]) for p in data["pairs"]]


def blas() -> dict:
    """The BLAS/OpenMP pools of a fresh process: default threads, and inside the engine."""
    code = ("import json, numpy, scipy.linalg; from threadpoolctl import threadpool_limits; "
            "from hcmpc.execution.runner import THREADS, blas_threads; d = blas_threads(); "
            "l = threadpool_limits(THREADS); print(json.dumps({'default': d, "
            "'engine': blas_threads()}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=_env()).stdout
    return json.loads(out)


def scaling(repeat: int) -> dict:
    runs: dict[int, list[dict]] = {1: [], 2: []}
    reference = None
    for r in range(repeat):
        for workers in ((1, 2) if r % 2 == 0 else (2, 1)):
            load_before = os.getloadavg()
            wall, cpu, data = _hcmpc([*SCALAR, "--workers", str(workers)])
            certs = _certificates(data)
            if reference is None:
                reference = certs
            elif certs != reference:
                raise SystemExit(f"--workers {workers} gave other certificates")
            load_after = os.getloadavg()
            runs[workers].append({"wall_s": wall, "cpu_s": cpu, "cpu_per_wall": cpu / wall,
                                  "sweep_s": data["elapsed_s"], "executor": data["executor"],
                                  "workers": data["workers"], "load_before": load_before,
                                  "load_after": load_after})
            print(f"  workers {workers}: {wall:6.1f} s wall, {cpu:6.1f} s CPU (user+sys), "
                  f"load {load_before[0]:.2f} -> {load_after[0]:.2f}", flush=True)
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    cpu = {k: statistics.median(r["cpu_s"] for r in v) for k, v in runs.items()}
    return {"command": "hcmpc sweep examples/scalar.toml --N 6:20 --Ntilde 2:10 --mode a-priori "
                       "--workers K --json", "runs": runs, "median_wall_s": med,
            "median_cpu_s": cpu, "speedup_wall": med[1] / med[2],
            "serial_cpu_per_wall": cpu[1] / med[1], "goal_speedup": 1.5,
            "same_certificates": True}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs of each worker count")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                             "execution_scaling.json"))
    args = parser.parse_args()
    result: dict = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                                "affinity": sorted(os.sched_getaffinity(0)),
                                "platform": platform.platform()},
                    "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                    "thread_variables_removed": [k for k in THREAD_VARIABLES if k in os.environ],
                    "blas": blas()}
    print(f"BLAS pools: {result['blas']}", flush=True)
    result["scalar"] = scaling(args.repeat)
    s = result["scalar"]
    print(f"median wall: 1 worker {s['median_wall_s'][1]:.1f} s, 2 workers "
          f"{s['median_wall_s'][2]:.1f} s: {s['speedup_wall']:.2f}x; serial CPU/wall "
          f"{s['serial_cpu_per_wall']:.2f}; load {os.getloadavg()[0]:.2f}")
    text = json.dumps(result, indent=2)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text + "\n")
    if args.json:
        print(text)


if __name__ == "__main__":
    main()
