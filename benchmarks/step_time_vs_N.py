"""Double integrator: closed-loop step time of the QP backends against the horizon N.

    taskset -c 1 .venv/bin/python benchmarks/step_time_vs_N.py                   # measure + plot
    taskset -c 1 .venv/bin/python benchmarks/step_time_vs_N.py --before OLD/src  # and compare
    .venv/bin/python benchmarks/step_time_vs_N.py --plot-only                    # re-plot

Measures like ``benchmarks/run_all.py`` (:func:`hcmpc.bench.run`): each closed
loop starts at the example's ``x0``, runs ``--steps`` steps with the previous
solution shifted as the warm start, and times ``shift + solve`` per step
(:class:`hcmpc.bench._controllers.HcmpcController.step`) with
``time.perf_counter``, gc paused; step 0 is left out and the repeats are
pooled into the median. The process CPU time of each step is recorded beside
it (on a shared machine a preempted step costs wall time, not CPU time).
The problem is the double integrator of Section VI-B with ``Ntilde = N / 2``
(the benchmark's ``N = 20, Ntilde = 10`` at ``N = 20``).

Every closed loop runs in a worker process; with ``--before SRC`` a second
worker imports hcmpc from ``SRC`` (another checkout's ``src``) and the two
code versions alternate loop by loop (order rotated between repeats), so a
slow phase of the machine hits both alike. Results go to
``benchmarks/results/step_time_vs_N.json``; ``docs/figures/step-time-vs-N.png``
is written atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "step_time_vs_N.json"
FIGURE = ROOT / "docs" / "figures" / "step-time-vs-N.png"
DEFAULT_N = (10, 20, 40, 60, 80, 100, 120, 150, 200)


def _write_atomic(path: Path, write) -> None:
    """Write ``path`` through a temporary sibling and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ----------------------------------------------------------------------------- worker
def _worker() -> None:
    """Serve ``{"N", "backend", "steps"}`` requests: one timed closed loop each (JSON lines)."""
    import gc

    import numpy as np

    import hcmpc
    from hcmpc.bench._cases import Variant
    from hcmpc.bench._controllers import HcmpcController
    from hcmpc.examples import double_integrator as di

    built: dict[tuple, tuple] = {}
    print(json.dumps({"hcmpc": str(Path(hcmpc.__file__).parent)}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        key = (req["N"], req["backend"])
        reply: dict = {}
        if key not in built:
            fam = di.problem(req["N"], max(2, req["N"] // 2))
            variant = Variant("", fam, fam.hc(), di.X0.copy(), "")
            start = time.perf_counter()
            built[key] = (HcmpcController(variant.ocp, req["backend"]), variant)
            reply["build_s"] = time.perf_counter() - start
        ctrl, variant = built[key]
        ocp = variant.ocp
        x = np.asarray(variant.x0, dtype=float).copy()
        wall, cpu, raws, J = [], [], [], 0.0
        ctrl.reset()
        gc.collect()
        gc.disable()
        try:  # the loop of hcmpc.bench._closed_loop, with the CPU time too
            for _ in range(req["steps"]):
                t0, c0 = time.perf_counter(), time.process_time()
                u, _ = ctrl.step(x)
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
                raws.append(ctrl.prev.raw_status)
                u = np.asarray(u, dtype=float).reshape(-1)
                J += float(ocp.cost(x, u))
                x = np.asarray(ocp.dynamics.step(x, u), dtype=float).reshape(-1)
        finally:
            gc.enable()
        reply.update(wall=wall[1:], cpu=cpu[1:], J=J,
                     recall_hits=sum(r == "recall" for r in raws))
        print(json.dumps(reply), flush=True)


class _Worker:
    def __init__(self, src: str | None) -> None:
        env = dict(os.environ)
        if src is not None:
            env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")]).rstrip(":")
        self.proc = subprocess.Popen([sys.executable, __file__, "--worker"], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.hcmpc = json.loads(self._read())["hcmpc"]

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("a benchmark worker stopped (see its error output above)")
        return line

    def loop(self, N: int, backend: str, steps: int) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"N": N, "backend": backend, "steps": steps}) + "\n")
        self.proc.stdin.flush()
        return json.loads(self._read())

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)


# ----------------------------------------------------------------------------- measurement
def measure(Ns: list[int], backends: list[str], steps: int, repeat: int,
            before: str | None) -> dict:
    """Median step time [us] per (code version, N, backend), interleaved across versions."""
    import numpy as np

    workers = {"after": _Worker(None)}
    if before is not None:
        workers["before"] = _Worker(before)
    runs: dict = {label: {"hcmpc": w.hcmpc, "rows": {b: {} for b in backends}}
                  for label, w in workers.items()}
    try:
        for N in Ns:
            jobs = [(label, b) for label in workers for b in backends]
            pooled: dict = {job: {"wall": [], "cpu": []} for job in jobs}
            for r in range(repeat + 1):  # round 0 builds and warms up, untimed
                for label, b in jobs[r % len(jobs):] + jobs[: r % len(jobs)]:
                    res = workers[label].loop(N, b, steps)
                    row = runs[label]["rows"][b].setdefault(str(N), {})
                    if "build_s" in res:
                        row["build_s"] = res["build_s"]
                    if r:
                        pooled[(label, b)]["wall"] += res["wall"]
                        pooled[(label, b)]["cpu"] += res["cpu"]
                    row["J"], row["recall_hits"] = res["J"], res["recall_hits"]
            for label, b in jobs:
                wall = np.array(pooled[(label, b)]["wall"]) * 1e6
                cpu = np.array(pooled[(label, b)]["cpu"]) * 1e6
                runs[label]["rows"][b][str(N)].update(
                    median_us=float(np.median(wall)), p95_us=float(np.percentile(wall, 95)),
                    cpu_median_us=float(np.median(cpu)), steps=int(wall.size))
                print(f"N = {N:4d}  {label:6s} {b:10s} median {np.median(wall):8.1f} us  "
                      f"(cpu {np.median(cpu):7.1f} us)  p95 {np.percentile(wall, 95):8.1f} us",
                      flush=True)
    finally:
        for w in workers.values():
            w.close()
    return runs


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"before": "--", "after": "-"}
    for label, run in sorted(data.get("runs", {}).items()):
        for name, rows in run["rows"].items():
            Ns = sorted(int(n) for n in rows if "median_us" in rows[n])
            ax.plot(Ns, [rows[str(n)]["median_us"] for n in Ns], styles.get(label, ":"),
                    marker="o", ms=3, label=f"{name} ({label})")
    ax.axhline(200.0, color="grey", lw=0.8)
    ax.annotate("200 µs", (0.01, 200.0), xycoords=("axes fraction", "data"), va="bottom",
                color="grey", fontsize=8)
    ax.set_xlabel("horizon N (Ntilde = N/2)")
    ax.set_ylabel("median closed-loop step [µs]")
    ax.set_yscale("log")
    ax.set_title("Double integrator: shift + solve per step (same machine, interleaved)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def markdown(data: dict) -> str:
    """The results as the table of ``docs/benchmarks.md`` (median wall / CPU µs per step)."""
    runs = data["runs"]
    labels = [lb for lb in ("after", "before") if lb in runs]
    cols = [(lb, b) for lb in labels for b in runs[lb]["rows"]]
    head = "| N | " + " | ".join(f"{b} ({lb})" for lb, b in cols) + " | recall hits |"
    lines = [head, "|---:|" + "---:|" * len(cols) + "---:|"]
    Ns = sorted({int(n) for lb, b in cols for n in runs[lb]["rows"][b]})
    for N in Ns:
        cells = []
        for lb, b in cols:
            row = runs[lb]["rows"][b].get(str(N), {})
            cells.append(f"{row['median_us']:.0f} / {row['cpu_median_us']:.0f}"
                         if "median_us" in row else "–")
        hits = runs["after"]["rows"][cols[0][1]].get(str(N), {}).get("recall_hits", "–")
        lines.append(f"| {N} | " + " | ".join(cells) + f" | {hits} of 99 |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--N", type=int, nargs="+", default=list(DEFAULT_N))
    parser.add_argument("--backends", nargs="+", default=["daqp", "daqp-fast"])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--before", help="src directory of the code to compare against")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--figure", type=Path, default=FIGURE)
    parser.add_argument("--plot-only", action="store_true")
    parser.add_argument("--markdown", action="store_true", help="print the docs table")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker()
        return 0
    data = json.loads(args.results.read_text()) if args.results.exists() else {"runs": {}}
    if not args.plot_only:
        started = time.strftime("%Y-%m-%dT%H:%M:%S")
        runs = measure(args.N, args.backends, args.steps, args.repeat, args.before)
        machine = {"python": platform.python_version(), "machine": platform.machine(),
                   "cpus": os.cpu_count(), "load_average_end": list(os.getloadavg()),
                   "affinity": sorted(os.sched_getaffinity(0))
                   if hasattr(os, "sched_getaffinity") else None}
        data = {"runs": runs, "machine": machine, "started": started,
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "settings": {"steps": args.steps, "repeat": args.repeat, "N": args.N,
                             "backends": args.backends, "before": args.before}}
        _write_atomic(args.results, lambda tmp: Path(tmp).write_text(json.dumps(data, indent=1)))
    plot(data, args.figure)
    if args.markdown:
        print(markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
