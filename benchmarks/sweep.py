"""Parallel sweeps (issue 12): speed-up of 2 workers over 1, and a quadrotor a posteriori sweep.

Run: python benchmarks/sweep.py [--repeat R] [--skip-quadrotor] [--json] [--out FILE]

Scalar: ``hcmpc sweep examples/scalar.toml --N 6:20 --Ntilde 2:10 --mode a-priori --workers K
--json`` as a user runs it (a fresh process each time, imports and pool start-up included), for
K = 1 and 2, interleaved (the order alternates between repeats), with the load average before
and after each run. Every run must give the same certificates.

Quadrotor: ``hcmpc sweep quadrotor --N 5:8 --Ntilde 2 --mode a-posteriori --backend sqp
--workers 2`` (the auxiliary problems on sqp too, chosen automatically) with an empty kernel cache: every row completes, and
the rows' ``built`` lists show that each worker built (and compiled) each solver once.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCALAR = ["sweep", str(ROOT / "examples" / "scalar.toml"), "--N", "6:20", "--Ntilde", "2:10",
          "--mode", "a-priori", "--json"]
QUADROTOR = ["sweep", "quadrotor", "--N", "5:8", "--Ntilde", "2", "--mode", "a-posteriori",
             "--backend", "sqp", "--workers", "2", "--json"]


def _hcmpc(args: list[str], env: dict[str, str] | None = None) -> tuple[float, dict, str]:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "hcmpc.cli", *args], capture_output=True,
                          text=True, check=False, env={**os.environ, **(env or {})})
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"hcmpc {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, json.loads(proc.stdout) if proc.stdout.strip() else {}, proc.stderr


def _certificates(data: dict) -> list:
    return [(p["N"], p["Ntilde"], p["status"], p["alpha_implicit"], p["omega_implicit"],
             p["alpha_rdp"], p["alpha_lcss"]) for p in data["pairs"]]


def scalar(repeat: int) -> dict:
    runs: dict[int, list[dict]] = {1: [], 2: []}
    reference = None
    for r in range(repeat):
        for workers in ((1, 2) if r % 2 == 0 else (2, 1)):
            load_before = os.getloadavg()
            wall, data, _ = _hcmpc([*SCALAR, "--workers", str(workers)])
            certs = _certificates(data)
            if reference is None:
                reference = certs
            elif certs != reference:
                raise SystemExit(f"--workers {workers} gave other certificates")
            runs[workers].append({"wall_s": wall, "sweep_s": data["elapsed_s"],
                                  "executor": data["executor"], "workers": data["workers"],
                                  "load_before": load_before, "load_after": os.getloadavg(),
                                  "recommendation": data["recommendation"]})
            print(f"  workers {workers}: {wall:6.1f} s wall ({data['elapsed_s']:.1f} s in the "
                  f"sweep), load {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}", flush=True)
    assert reference is not None
    med = {k: statistics.median(r["wall_s"] for r in v) for k, v in runs.items()}
    sweep_med = {k: statistics.median(r["sweep_s"] for r in v) for k, v in runs.items()}
    pairs = sum(1 for c in reference if c[2] != "skipped")
    return {"command": "hcmpc " + " ".join(SCALAR[:1] + ["examples/scalar.toml"] + SCALAR[2:])
            + " --workers K", "pairs": len(reference), "evaluated": pairs, "runs": runs,
            "median_wall_s": med, "median_sweep_s": sweep_med,
            "speedup_wall": med[1] / med[2], "speedup_sweep": sweep_med[1] / sweep_med[2],
            "same_certificates": True}


def quadrotor() -> dict:
    with tempfile.TemporaryDirectory(prefix="hcmpc-bench-sweep-") as folder:
        cache = Path(folder) / "cache"
        out = Path(folder) / "quadrotor.json"
        load_before = os.getloadavg()
        wall, _, err = _hcmpc([*QUADROTOR, "--out", str(out)], {"HCMPC_CACHE_DIR": str(cache)})
        data = json.loads(out.read_text())
        kernels = sorted(p.name for p in (cache / "kernels").glob("*.so"))
    rows = data["rows"]
    builds = Counter((r["worker"], key) for r in rows for key in r.get("built") or ())
    per_worker = Counter(worker for worker, _ in builds)
    return {
        "command": "hcmpc " + " ".join(QUADROTOR), "wall_s": wall,
        "load_before": load_before, "load_after": os.getloadavg(),
        "pairs": [{k: p[k] for k in ("N", "Ntilde", "status", "alpha", "alpha_by",
                                     "alpha_implicit", "omega_implicit", "mean_solve_ms",
                                     "max_solve_ms", "elapsed_s")} for p in data["pairs"]],
        "all_completed": all(p["status"] == "completed" for p in data["pairs"]),
        "solvers_built_per_worker": dict(per_worker),
        "most_builds_of_one_solver_in_one_worker": max(builds.values()) if builds else 0,
        "distinct_solvers": len({key for _, key in builds}),
        "kernels_compiled": len(kernels), "stderr_tail": err[-400:],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=2, help="runs per worker count")
    parser.add_argument("--skip-quadrotor", action="store_true", help="scalar part only")
    parser.add_argument("--skip-scalar", action="store_true", help="quadrotor part only")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    args = parser.parse_args()
    result: dict = {"machine": {"python": platform.python_version(),
                                "processor": platform.processor(), "cpus": os.cpu_count(),
                                "affinity": sorted(os.sched_getaffinity(0)),
                                "platform": platform.platform()}}
    if not args.skip_scalar:
        print("scalar a priori sweep, 15 x 9 pairs:", flush=True)
        result["scalar"] = s = scalar(args.repeat)
        print(f"speed-up of 2 workers over 1: {s['speedup_wall']:.2f}x wall "
              f"({s['speedup_sweep']:.2f}x inside the sweep)")
    if not args.skip_quadrotor:
        print("quadrotor a posteriori sweep, 4 pairs, sqp, 2 workers:",
              flush=True)
        result["quadrotor"] = q = quadrotor()
        print(f"  {q['wall_s']:.0f} s, all completed: {q['all_completed']}, solvers built per "
              f"worker: {q['solvers_built_per_worker']}, most builds of one solver in one "
              f"worker: {q['most_builds_of_one_solver_in_one_worker']}, kernels compiled: "
              f"{q['kernels_compiled']}")
    text = json.dumps(result, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    if args.json:
        print(text)


if __name__ == "__main__":
    main()
