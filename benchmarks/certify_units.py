"""Global certification as work units (issue 22): same report on every executor, resume, scaling.

Run: python benchmarks/certify_units.py [--config mass_spring_damper] [--N 6] [--Ntilde 3]
     [--split 1] [--unit-cells K] [--skip-cli]

1. ``hcmpc certify CONFIG --mode a-priori --split K`` with ``--workers 1``, ``--workers 2``
   and ``--scheduler tcp://127.0.0.1:PORT`` (a scheduler and two workers started with the
   ``dask`` command line); then a run stopped by SIGTERM once half its units are done, followed by
   the same command, which resumes from its ``--checkpoint`` (the default). Every report's certificates (status, value,
   witness value and state, reason) and constants are compared with the first.
2. Scaling, measured on this machine: from the serial run's evidence, the serial part
   (set-up and merge) over the total, the unit count and the largest unit's share of the
   unit work, and the projected speed-up on 8, 32 and 128 workers: the serial part plus the
   makespan of the measured unit times scheduled longest-first on ``p`` workers (Amdahl
   with the measured unit sizes; transfer times are not included).

Writes ``benchmarks/results/certify_units.json``.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "certify_units.json"
HCMPC = [sys.executable, "-m", "hcmpc.cli"]
#: the ``dask`` command line next to this interpreter (``dask scheduler``, ``dask worker``)
DASK = [str(Path(sys.executable).with_name("dask")), "scheduler"]
WORKER = [str(Path(sys.executable).with_name("dask")), "worker"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _certify(base: list[str], out: Path, *extra: str,
             stop_at: tuple[Path, int] | None = None) -> tuple[int, float]:
    """Run ``hcmpc certify``; with ``stop_at = (checkpoint, k)`` send SIGTERM once the
    checkpoint holds ``k`` finished units (half the work)."""
    start = time.perf_counter()
    proc = subprocess.Popen([*HCMPC, "certify", *base, "--json", "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if stop_at is not None:
        path, k = stop_at
        while proc.poll() is None:
            if path.exists() and len(path.read_text().splitlines()) - 1 >= k:
                proc.send_signal(signal.SIGTERM)
                break
            time.sleep(0.05)
    code = proc.wait()
    return code, time.perf_counter() - start


def _signature(path: Path) -> dict:
    data = json.loads(path.read_text())
    certs = {k: (v["status"], v["value"], v["witness_value"], v["witness_state"], v["reason"])
             for k, v in data["certificates"].items()}
    return {"certificates": certs, "constants": data["constants"],
            "cells": data["evidence"]["cells"]}


def _makespan(times: list[float], p: int) -> float:
    """Longest-processing-time-first schedule of ``times`` on ``p`` workers."""
    loads = [0.0] * p
    for t in sorted(times, reverse=True):
        i = loads.index(min(loads))
        loads[i] += t
    return max(loads)


def dag_makespan(times: dict[str, float], parents: dict[str, list[str]], p: int) -> float:
    """List schedule of the units ``times`` on ``p`` workers, none before its parents finished.

    A ready unit with the longest path to the end (its own time plus its longest chain of
    descendants) starts first; parents not in ``times`` are taken as done.
    """
    children: dict[str, list[str]] = {k: [] for k in times}
    waiting = {k: 0 for k in times}
    for key in times:
        for parent in parents.get(key, []):
            if parent in times:
                children[parent].append(key)
                waiting[key] += 1
    level: dict[str, float] = {}
    for key in _topological(times, children, parents)[::-1]:
        level[key] = times[key] + max((level[c] for c in children[key]), default=0.0)
    ready = [(-level[k], k) for k, n in waiting.items() if n == 0]
    heapq.heapify(ready)
    running: list[tuple[float, str]] = []
    now = 0.0
    while ready or running:
        while ready and len(running) < p:
            _, key = heapq.heappop(ready)
            heapq.heappush(running, (now + times[key], key))
        now, key = heapq.heappop(running)
        for child in children[key]:
            waiting[child] -= 1
            if waiting[child] == 0:
                heapq.heappush(ready, (-level[child], child))
    return now


def _topological(times: dict[str, float], children: dict[str, list[str]],
                 parents: dict[str, list[str]]) -> list[str]:
    order, seen = [], set()
    stack = [k for k in times if not any(q in times for q in parents.get(k, []))]
    indegree = {k: sum(q in times for q in parents.get(k, [])) for k in times}
    while stack:
        key = stack.pop()
        if key in seen:
            continue
        seen.add(key)
        order.append(key)
        for child in children[key]:
            indegree[child] -= 1
            if indegree[child] == 0:
                stack.append(child)
    return order


def scaling(evidence: dict, unit_times: list[float], wall: float) -> dict:
    """Serial fraction, unit sizes and projected speed-ups from one serial run.

    Two serial parts: the global method's own (set-up and merge, with the witness
    re-evaluation) and the whole command's (``wall`` minus the unit work: start-up,
    the invariance check, building solvers, the other certificates, the closed loop).
    Balanced units (``unit_cells``) are scheduled over their DAG
    (:func:`~hcmpc.certificates.bounds.balance.dependencies`) with their CPU seconds.
    """
    dag = evidence.get("unit_cpu_s")
    if dag:
        from hcmpc.certificates.bounds.balance import dependencies

        unit_times = list(dag.values())
        parents = dependencies(list(dag))
    units_s = sum(unit_times)
    out: dict = {"units": len(unit_times), "units_s": units_s,
                 "largest_unit_share": max(unit_times) / units_s,
                 "command_s": wall, "global_s": evidence["elapsed_s"]}
    for label, serial in (("global", evidence["setup_s"] + evidence["merge_s"]),
                          ("command", wall - units_s)):
        total = serial + units_s
        out[f"{label}_serial_s"] = serial
        out[f"{label}_serial_fraction"] = serial / total
        for p in (8, 32, 128):
            span = dag_makespan(dag, parents, p) if dag else _makespan(unit_times, p)
            out[f"{label}_speedup_{p}"] = total / (serial + span)
    return out


def _unit_times(checkpoint: Path) -> list[float]:
    lines = checkpoint.read_text().splitlines()[1:]
    return [json.loads(line)["elapsed"] for line in lines]


def run(config: str, N: int, Nt: int, split: int, cli: bool = True,
        unit_cells: int = 0) -> dict:
    base = [config, "--mode", "a-priori", "--N", str(N), "--Ntilde", str(Nt),
            "--split", str(split), "--unit-cells", str(unit_cells), "--steps", "1"]
    tmp = Path(tempfile.mkdtemp(prefix="hcmpc-units-"))
    rows: dict = {}
    ckpt = tmp / "serial.ckpt"
    code, t1 = _certify(base, tmp / "w1.json", "--workers", "1", "--checkpoint", str(ckpt))
    rows["workers_1"] = {"exit": code, "seconds": t1}
    reference = _signature(tmp / "w1.json")
    evidence = json.loads((tmp / "w1.json").read_text())["evidence"]
    result = {"config": config, "N": N, "Ntilde": Nt, "split": split, "unit_cells": unit_cells,
              "scaling": scaling(evidence, _unit_times(ckpt), t1), "runs": rows}
    if not cli:
        return result
    code, t = _certify(base, tmp / "w2.json", "--workers", "2")
    rows["workers_2"] = {"exit": code, "seconds": t,
                         "same_report": _signature(tmp / "w2.json") == reference}
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([*DASK, "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    time.sleep(3)
    procs += [subprocess.Popen([*WORKER, address, "--nthreads", "1", "--no-dashboard"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
              for _ in range(2)]
    try:
        code, t = _certify(base, tmp / "dask.json", "--scheduler", address)
        rows["dask_scheduler_2_workers"] = {"exit": code, "seconds": t,
                                            "same_report": _signature(tmp / "dask.json")
                                            == reference}
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=30)
    ck = tmp / "stopped.ckpt"
    half = max(1, evidence["units"] // 2)
    code, t = _certify(base, tmp / "stopped.json", "--checkpoint", str(ck), stop_at=(ck, half))
    stopped = json.loads((tmp / "stopped.json").read_text())
    rows["sigterm_at_half"] = {"exit": code, "seconds": t, "partial": stopped.get("partial"),
                               "units_done": stopped.get("evidence", {}).get("units_done"),
                               "units": stopped.get("evidence", {}).get("units")}
    code, t = _certify(base, tmp / "resumed.json", "--checkpoint", str(ck))  # resumes
    rows["resumed"] = {"exit": code, "seconds": t,
                       "same_report": _signature(tmp / "resumed.json") == reference}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="mass_spring_damper")
    parser.add_argument("--N", type=int, default=6)
    parser.add_argument("--Ntilde", type=int, default=3)
    parser.add_argument("--split", type=int, default=1)
    parser.add_argument("--unit-cells", type=int, default=0,
                        help="balanced units of at most K cells (projected over their DAG)")
    parser.add_argument("--skip-cli", action="store_true",
                        help="only the serial run and the scaling numbers")
    args = parser.parse_args()
    result = run(args.config, args.N, args.Ntilde, args.split, not args.skip_cli,
                 args.unit_cells)
    result["machine"] = {"cpus": os.cpu_count(), "processor": platform.processor(),
                         "load_average": os.getloadavg()}
    print(json.dumps(result, indent=1))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
