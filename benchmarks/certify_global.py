"""Time the global a priori certification (issue 9) per (N, Ntilde) pair for nx = 2, 3, 4.

Run: python benchmarks/certify_global.py [--nx 2 3 4] [--seed 0] [--time-limit 600]

For each ``nx`` one random linear box instance (seeded; ``nu = 1`` for ``nx = 2``,
``nu = 2`` otherwise) is certified for every pair ``3 <= N <= 6``, ``2 <= Ntilde <= N - 1``
with ``certify(HCMPC(problem), simulate=False)`` (default options: every certificate,
tolerance 1e-6), a fresh controller per pair so that every set-up is timed. The instance:
``X1 = [-w, w]`` is control invariant by construction (``A = A_cl - B K`` with
``||W^-1 A_cl W||_inf = 0.95``, so ``u = K x`` keeps ``X1`` invariant), checked with
``hcmpc.checks.check_control_invariance``; ``U`` is 1.05-1.3 times the box that ``K X1`` needs,
``X2 = 2.5 X1``. Prints a markdown table and writes ``benchmarks/results/certify_global.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc._io import atomic_write_text
from hcmpc.certificates import certify
from hcmpc.checks import check_control_invariance

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "certify_global.json"
#: the certificates the global method proves with default options
GLOBAL = ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_lcss")
PAIRS = [(N, Nt) for N in range(3, 7) for Nt in range(2, N)]


def box_instance(nx: int, nu: int, seed: int) -> HCMPCProblem:
    """A random box instance whose ``X1`` is control invariant by construction."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.6, 2.0, size=nx)
    D = rng.normal(size=(nx, nx))
    D *= 0.95 / np.abs(D).sum(axis=1).max()  # ||D||_inf = 0.95
    A_cl = np.diag(w) @ D @ np.diag(1 / w)
    B = rng.normal(size=(nx, nu))
    K = 0.6 * rng.normal(size=(nu, nx))
    A = A_cl - B @ K
    need = np.abs(K) @ w  # max of |(K x)_i| over the box
    U = Box(-need * rng.uniform(1.05, 1.3, nu), need * rng.uniform(1.05, 1.3, nu))
    M = rng.normal(size=(nx, nx))
    Q = np.eye(nx) + M @ M.T / nx
    R = np.diag(rng.uniform(0.1, 2.0, nu))
    problem = HCMPCProblem(LinearDynamics(A, B), QuadraticCost(Q, R), U, Box(-w, w, name="X1"),
                           Box(-2.5 * w, 2.5 * w, name="X2"), 4, 2)
    check = check_control_invariance(problem)
    if check.invariant is not True:  # pragma: no cover - the construction guarantees it
        raise RuntimeError(f"X1 is not control invariant: {check.reason}")
    return problem


def _status(report, name: str) -> str:
    """``certified``, or why not in a few words (the full reason is stored in the JSON)."""
    c = report[name]
    if c.status == "certified":
        return "certified"
    if "proof tolerance" in c.reason:
        return "0 within the tolerance"
    if "not closed" in c.reason or "partition" in c.reason or "not proven" in c.reason:
        return "unproven"
    return "out of range" if c.value is not None else c.status


def run(nxs: tuple[int, ...] = (2, 3, 4), seed: int = 0, time_limit: float = 600.0) -> dict:
    rows = []
    for nx in nxs:
        nu = 1 if nx == 2 else 2
        base = box_instance(nx, nu, seed + nx)
        for N, Nt in PAIRS:
            problem = base.with_horizons(N, Nt)
            start = time.perf_counter()
            report = certify(HCMPC(problem), simulate=False, time_limit=time_limit)
            elapsed = time.perf_counter() - start
            statuses = {name: _status(report, name) for name in GLOBAL}
            reasons = {name: report[name].reason for name in GLOBAL if report[name].reason}
            rows.append({
                "nx": nx, "nu": nu, "N": N, "Ntilde": Nt, "seconds": elapsed,
                "method": report.method, "cells": report.evidence_details.get("cells"),
                "statuses": statuses, "values": {n: report[n].value for n in GLOBAL},
                "reasons": reasons,
                "all_certified": all(s == "certified" for s in statuses.values()),
                "all_proven": "unproven" not in statuses.values(),
                "max_gap": max((report[n].gap for n in GLOBAL if report[n].gap is not None),
                               default=None),
            })
            print(f"nx={nx} ({N},{Nt}) {elapsed:.2f} s, {rows[-1]['cells']} cells", flush=True)
    return {
        "rows": rows,
        "seed": seed,
        "time_limit_s": time_limit,
        "machine": {"nproc": os.cpu_count(), "cpu": _cpu_model(), "python":
                    platform.python_version(), "platform": platform.platform(),
                    "loadavg_end": list(os.getloadavg())},
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def table(out: dict) -> str:
    lines = ["| nx | nu | (N, Ñ) | cells | seconds | all certified | not certified (why) |",
             "|---:|---:|---|---:|---:|---|---|"]
    for r in out["rows"]:
        why = ", ".join(f"{k} ({v})" for k, v in r["statuses"].items() if v != "certified")
        lines.append(f"| {r['nx']} | {r['nu']} | ({r['N']},{r['Ntilde']}) | {r['cells']} | "
                     f"{r['seconds']:.2f} | {'yes' if r['all_certified'] else 'no'} | "
                     f"{why or '–'} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nx", type=int, nargs="+", default=[2, 3, 4])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=600.0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    out = run(tuple(args.nx), args.seed, args.time_limit)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(out, indent=1, allow_nan=False) + "\n")
    print(table(out))
    print(f"\nmachine: {out['machine']['nproc']} cores, {out['machine']['cpu']}, load average "
          f"{', '.join(f'{v:.2f}' for v in out['machine']['loadavg_end'])}; wrote {args.out}")


if __name__ == "__main__":
    main()
