"""Global certification of *hard* instances (issues 22, 31): time, cells and units vs nx and N.

Run: python benchmarks/certify_hard.py [--nx 2 3 4 5 6] [--N 5 10] [--Ntilde 2]
     [--time-limit 300] [--seed 0 | --instance-seed S [S ...]] [--split 0 8] [--before]
     [--fragments]
     [--unit-cells 0 16] [--figure docs/figures/certify_hard.png] [--out FILE]

An instance per ``nx`` (``nu = 1`` for ``nx <= 3``, else 2; seeded): ``A`` unstable (spectral
radius 1.05-1.25), ``X1`` the maximal control invariant subset of a box under a box ``U``
(``hcmpc.sets.invariant.control_invariant_set``; the box itself is not invariant, so the
constraints are active near the boundary of ``X1``), verified by
``check_control_invariance``; ``X2 = 2.5`` times ``X1``'s bounding box. Each ``(N, N // 2)`` is
certified with ``certify(HCMPC(problem), simulate=False, time_limit=...)`` and default
options otherwise (``--Ntilde``: one Ñ for every row), its units written to a checkpoint to
read their times and simplices. ``--before`` also runs, side by side in the same process,
the work of the code before issue 31 (every ratio, the sigma constants and the baseline, no
tangent-plane proofs, a leaf per piece of the space splitting); ``--fragments`` the current code
with only the partition as before (a leaf per piece: ``partition.REGIONS`` off). Per row: wall and CPU seconds, the load average before it, cells,
simplices, units done, the certificates proven, the serial fraction (set-up and merge over the
global method's time), the largest unit's share of the unit work and the projected speed-up
on 8, 32 and 128 workers (the serial part plus the longest-first makespan of the measured
unit times). Unit sizes are the units' CPU seconds. ``--unit-cells K``: also balanced units
(:mod:`hcmpc.certificates.bounds.balance`), projected over their DAG (a bounding unit after
the exploration units of its part, a later pass after the pass before), each such row also
against the *unsplit* work (the set-up, merge and unit CPU seconds of the same instance's
``split 0``, ``unit_cells 0`` row: ``vs_unsplit_P``). Writes
``benchmarks/results/certify_hard.json``, prints a markdown table, and draws the figure when
asked.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from certify_units import _makespan, dag_makespan

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost
from hcmpc.bench._machine import machine_with_threads
from hcmpc.certificates import ExecutionOptions, certify
from hcmpc.certificates.bounds import balance, bernstein, partition
from hcmpc.checks import check_control_invariance
from hcmpc.exceptions import HCMPCError
from hcmpc.sets.invariant import InvariantSetOptions, control_invariant_set

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "certify_hard.json"
CERTS = ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_lcss")


def hard_instance(nx: int, seed: int, attempts: int = 40) -> HCMPCProblem:
    """Unstable ``A``; ``X1`` the maximal control invariant subset of a box that is not invariant."""
    rng = np.random.default_rng(seed)
    nu = 1 if nx <= 3 else 2
    for _ in range(attempts):
        A = np.eye(nx) + 0.4 * rng.normal(size=(nx, nx))
        A *= rng.uniform(1.05, 1.25) / max(abs(np.linalg.eigvals(A)))
        B = rng.normal(size=(nx, nu))
        w = rng.uniform(0.6, 2.0, size=nx)
        U = Box(-rng.uniform(0.4, 1.5, nu), rng.uniform(0.4, 1.5, nu))
        X = Box(-w, w)
        if check_control_invariance(HCMPCProblem(LinearDynamics(A, B), QuadraticCost(
                np.eye(nx), np.eye(nu)), U, X, Box(-3 * w, 3 * w), 3, 2)).invariant:
            continue  # the box is invariant already: not a hard instance
        try:
            res = control_invariant_set(LinearDynamics(A, B), X, U,
                                        InvariantSetOptions(max_iterations=30, max_facets=24))
        except (HCMPCError, ValueError):  # ValueError: an unbounded iterate (6-D, seed 6)
            continue
        if not res.verified:
            continue
        X1 = res.polytope("X1")
        from hcmpc.sets._polyhedra import vertices

        outer = np.max(np.abs(vertices(res.H, res.h)), axis=0)
        if np.min(outer) < 0.1 * np.min(w):
            continue
        M = rng.normal(size=(nx, nx))
        try:
            problem = HCMPCProblem(LinearDynamics(A, B), QuadraticCost(
                np.eye(nx) + M @ M.T / nx, np.eye(nu)), U, X1,
                Box(-2.5 * outer, 2.5 * outer, name="X2"), 4, 2)
        except HCMPCError:
            continue  # e.g. a truncated set without the origin
        if check_control_invariance(problem).invariant is True:
            return problem
    raise RuntimeError(f"no hard instance for nx = {nx} (seed {seed})")


def row(problem: HCMPCProblem, N: int, time_limit: float, split: int = 0,
        ntilde: int | None = None, code: str = "now", unit_cells: int = 0) -> dict:
    """Certify ``problem`` at ``(N, ntilde or N // 2)``: times, cells, simplices, units.

    ``code``: ``"now"``; ``"before"``: the work of the code before issue 31, side by side
    (every ratio, the sigma constants and the baseline included, no tangent-plane proofs, a
    leaf per piece of the partition; the round-off margin stays the rigorous one);
    ``"fragments"``: the current code with a leaf per piece. ``unit_cells``: balanced units
    (:mod:`hcmpc.certificates.bounds.balance`), projected over their DAG. Unit sizes are
    CPU seconds (this machine is shared: wall times are noisy).
    """
    Nt = ntilde if ntilde is not None else max(2, N // 2)
    before = code == "before"
    extra = {"sigma": (0.5, 0.5, 0.5, 0.5), "baseline": True} if before else {}
    bernstein.CURVATURE = not before
    partition.REGIONS = code == "now"
    load = os.getloadavg()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            ckpt = Path(tmp) / "units.ckpt"
            start, cpu = time.perf_counter(), time.process_time()
            report = certify(HCMPC(problem.with_horizons(N, Nt)), simulate=False,
                             time_limit=time_limit, split=split,
                             execution=ExecutionOptions(checkpoint=ckpt),
                             unit_cells=unit_cells, **extra)
            seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
            # no checkpoint: no unit ran (the report says why, e.g. another method)
            lines = ckpt.read_text().splitlines()[1:] if ckpt.exists() else []
            records = [json.loads(line) for line in lines]
    finally:
        bernstein.CURVATURE = partition.REGIONS = True
    ev = report.evidence_details
    times = ev.get("unit_cpu_s") or {r["key"]: r.get("cpu", r["elapsed"]) for r in records}
    unit_s = list(times.values())
    serial = ev.get("setup_s", 0.0) + ev.get("merge_s", 0.0)
    total = serial + sum(unit_s)
    parents = balance.dependencies(list(times)) if unit_cells else {}
    out = {"nx": problem.nx, "nu": problem.nu, "N": N, "Ntilde": Nt, "split": split,
           "unit_cells": unit_cells, "units_cpu_s": sum(unit_s), "serial_s": serial,
           "before": before, "code": code, "seconds": seconds, "cpu_seconds": cpu,
           "load_before": list(load), "load_after": list(os.getloadavg()),
           "method": report.method, "cells": ev.get("cells", 0), "simplices": int(sum(r["simplices"] for r in records)),
           "units": ev.get("units", 0), "units_done": ev.get("units_done", 0),
           "facets_X1": int(problem.X1.affine_rows().count),
           "certified": [n for n in CERTS if n in report.certificates
                         and report[n].status == "certified"],
           "values": {n: report[n].value for n in CERTS if n in report.certificates},
           "why_not": {n: report[n].reason for n in CERTS
                       if n in report.certificates and report[n].status != "certified"},
           "skipped_ratios": len(ev.get("skipped_ratios", [])),
           "serial_fraction": serial / total if total else None,
           "largest_unit_share": max(unit_s) / sum(unit_s) if unit_s else None}
    for p in (8, 32, 128):
        span = dag_makespan(times, parents, p) if unit_cells else _makespan(unit_s, p)
        out[f"makespan_{p}"] = serial + span
        out[f"speedup_{p}"] = total / (serial + span) if unit_s else None
    return out


def against_unsplit(rows: list[dict]) -> None:
    """Each row's projected speed-up against the unsplit work of the same instance and (N, Ñ).

    The unsplit work is the set-up, merge and unit CPU seconds of the row with
    ``split = 0`` and ``unit_cells = 0`` (one unit per group); a row's projection is that
    total over its own serial part plus its makespan on ``p`` workers.
    """
    for r in rows:
        base = next((b for b in rows if (b["nx"], b["N"], b["Ntilde"], b.get("instance_seed"))
                     == (r["nx"], r["N"], r["Ntilde"], r.get("instance_seed"))
                     and not b["split"] and not b.get("unit_cells")
                     and b.get("code", "before" if b.get("before") else "now") == "now"), None)
        if base is None or r.get("before") or r.get("code") == "fragments":
            continue
        unsplit = base["serial_s"] + base["units_cpu_s"]
        r["unsplit_cpu_s"] = unsplit
        for p in (8, 32, 128):
            r[f"vs_unsplit_{p}"] = unsplit / r[f"makespan_{p}"]


def table(rows: list[dict]) -> str:
    lines = [("| nx | nu | seed | (N, Ñ) | split | code | cells | simplices | units | wall s | "
              "CPU s | load | certified | largest unit | speed-up 8 / 32 / 128 |"),
             "|---:|---:|---:|---|---:|---|---:|---:|---|---:|---:|---:|---|---:|---|"]
    for r in rows:
        key = "vs_unsplit" if r.get("unit_cells") and "vs_unsplit_8" in r else "speedup"
        sp = " / ".join(f"{r[f'{key}_{p}']:.1f}" if r[f"{key}_{p}"] else "–"
                        for p in (8, 32, 128))
        if key == "vs_unsplit":
            sp += " (vs unsplit)"
        big = f"{r['largest_unit_share']:.2f}" if r["largest_unit_share"] is not None else "–"
        lines.append(f"| {r['nx']} | {r['nu']} | {r.get('instance_seed', '')} | "
                     f"({r['N']},{r['Ntilde']}) | {r.get('split', 0)} | "
                     f"{_code(r)} | {r['cells']} | "
                     f"{r.get('simplices', 0)} | {r['units_done']} of {r['units']} | "
                     f"{r['seconds']:.1f} | {r.get('cpu_seconds', float('nan')):.1f} | "
                     f"{r.get('load_before', [float('nan')])[0]:.1f} | "
                     f"{', '.join(r['certified']) or 'none'} | {big} | {sp} |")
    return "\n".join(lines)


def _code(r: dict) -> str:
    if r.get("before") or r.get("code") == "fragments":
        return r.get("code", "before")
    return f"balanced {r['unit_cells']}" if r.get("unit_cells") else "now"


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(12, 3.5))
    for nx in sorted({r["nx"] for r in rows}):
        mine = sorted((r for r in rows if r["nx"] == nx and _code(r) == "now"
                       and not r.get("split") and not r.get("unit_cells")), key=lambda r: r["N"])
        for ax, key in ((ax1, "cpu_seconds"), (ax2, "cells"), (ax3, "simplices")):
            ax.plot([r["N"] for r in mine], [max(r.get(key) or 0, 1e-2) for r in mine], "o-",
                    label=f"nx = {nx}")
    ax1.set(xlabel="N", ylabel="CPU seconds", yscale="log")
    ax2.set(xlabel="N", ylabel="cells", yscale="log")
    ax3.set(xlabel="N", ylabel="simplices examined", yscale="log")
    ax1.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def _variants(args: argparse.Namespace) -> list[tuple[int, int, bool]]:
    """(split, unit_cells, code) of each row of one (nx, N): the unsplit run first."""
    codes = ["before"] * args.before + ["fragments"] * args.fragments + ["now"]
    out = [(split, 0, code) for split in args.split for code in codes]
    out += [(0, cells, "now") for cells in args.unit_cells if cells]
    if any(cells for cells in args.unit_cells) and (0, 0, "now") not in out:
        out.insert(0, (0, 0, "now"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, nargs="+", default=[2, 3, 4, 5, 6])
    parser.add_argument("--N", type=int, nargs="+", default=[5, 10])
    parser.add_argument("--Ntilde", type=int, default=None,
                        help="Ñ of every row (default N // 2)")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--instance-seed", type=int, nargs="+", default=None,
                        help="the instance seeds themselves, a row each (default seed + nx)")
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--split", type=int, nargs="+", default=[0])
    parser.add_argument("--unit-cells", type=int, nargs="+", default=[0],
                        help="0: one unit per group; K: balanced units of at most K cells")
    parser.add_argument("--before", action="store_true",
                        help="also the pre-issue-31 work, side by side, in this process")
    parser.add_argument("--fragments", action="store_true",
                        help="also the current code with a leaf per piece, side by side")
    args = parser.parse_args()
    rows = []
    info = machine_with_threads()
    for nx, seed in [(n, seed) for n in args.nx for seed in (args.instance_seed or [args.seed + n])]:
        problem = hard_instance(nx, seed)
        for N in args.N:
            for split, cells, code in _variants(args):
                rows.append({**row(problem, N, args.time_limit, split, args.Ntilde, code,
                                   cells), "instance_seed": seed})
                against_unsplit(rows)
                print(json.dumps(rows[-1]), flush=True)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps({"rows": rows, "time_limit": args.time_limit,
                                                "machine": info}, indent=1) + "\n")
    print(table(rows))
    if args.figure is not None:
        figure(rows, args.figure)


if __name__ == "__main__":
    main()
