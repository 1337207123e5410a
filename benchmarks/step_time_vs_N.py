"""Double integrator: closed-loop step time of the QP backends against the horizon N.

    taskset -c 1 .venv/bin/python benchmarks/step_time_vs_N.py                 # measure + plot
    .venv/bin/python benchmarks/step_time_vs_N.py --N 20 100 --label before    # other code
    .venv/bin/python benchmarks/step_time_vs_N.py --plot-only                  # re-plot the JSON

Measures like ``benchmarks/run_all.py`` (:func:`hcmpc.bench.run`): each closed
loop starts at the example's ``x0``, runs ``--steps`` steps with the previous
solution shifted as the warm start, and times ``shift + solve`` per step with
``time.perf_counter`` (gc paused); step 0 is left out and the repeats are
pooled into the median. The backends run interleaved (round-robin, order
rotated between repeats), so a slow phase of the machine hits them alike.
The problem is the double integrator of Section VI-B with ``Ntilde = N / 2``
(the benchmark's ``N = 20, Ntilde = 10`` at ``N = 20``).

Results are merged into ``benchmarks/results/step_time_vs_N.json`` under
``--label`` (default ``after``): run the script once with the current code and
once with another checkout on ``PYTHONPATH`` (``--label before``) to compare on
the same machine. ``docs/figures/step-time-vs-N.png`` is written atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "step_time_vs_N.json"
FIGURE = ROOT / "docs" / "figures" / "step-time-vs-N.png"
DEFAULT_N = (10, 20, 40, 60, 80, 100, 120, 150, 200)


def _write_atomic(path: Path, write) -> None:
    """Write ``path`` through a temporary sibling and ``os.replace`` (works with any hcmpc)."""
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


def measure(Ns: list[int], backends: list[str], steps: int, repeat: int) -> dict:
    """Median step time [us] per (N, backend), with the closed-loop cost and recall hits."""
    import numpy as np

    import hcmpc
    from hcmpc.bench import _closed_loop
    from hcmpc.bench._cases import Variant
    from hcmpc.bench._controllers import HcmpcController
    from hcmpc.examples import double_integrator as di

    out: dict = {"hcmpc": str(Path(hcmpc.__file__).parent), "rows": {}}
    for N in Ns:
        fam = di.problem(N, max(2, N // 2))
        variant = Variant(f"N={N}", fam, fam.hc(), di.X0.copy(), "")
        built = {}
        for name in backends:
            start = time.perf_counter()
            built[name] = HcmpcController(variant.ocp, name)
            out["rows"].setdefault(name, {})[str(N)] = {"build_s": time.perf_counter() - start}
        for name in backends:  # an untimed pass: how many steps the active-set recall solved
            ctrl, hits = built[name], [0]

            def counting(x, warm_start=None, check=True, _solve=ctrl.solver.solve, _hits=hits):
                sol = _solve(x, warm_start=warm_start, check=check)
                _hits[0] += sol.raw_status == "recall"
                return sol

            ctrl.solver.solve = counting
            _closed_loop(ctrl, variant, steps)
            del ctrl.solver.solve
            out["rows"][name][str(N)]["recall_hits"] = hits[0]
        times: dict[str, list[float]] = {name: [] for name in backends}
        for r in range(repeat):
            order = backends[r % len(backends):] + backends[: r % len(backends)]
            for name in order:
                res = _closed_loop(built[name], variant, steps)
                if res["error"]:
                    raise RuntimeError(f"{name} at N = {N}: {res['error']}")
                times[name] += res["times"][1:]
                out["rows"][name][str(N)]["J"] = res["J"]
        for name in backends:
            ts = np.array(times[name]) * 1e6
            out["rows"][name][str(N)].update(
                median_us=float(np.median(ts)), p95_us=float(np.percentile(ts, 95)),
                steps=int(ts.size))
            print(f"N = {N:4d}  {name:10s} median {np.median(ts):8.1f} us  "
                  f"p95 {np.percentile(ts, 95):8.1f} us", flush=True)
    return out


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"before": "--", "after": "-"}
    for label, run in sorted(data.get("runs", {}).items()):
        for name, rows in run["rows"].items():
            Ns = sorted(int(n) for n in rows)
            ax.plot(Ns, [rows[str(n)]["median_us"] for n in Ns], styles.get(label, ":"),
                    marker="o", ms=3, label=f"{name} ({label})")
    ax.axhline(200.0, color="grey", lw=0.8)
    ax.annotate("200 µs", (0.01, 200.0), xycoords=("axes fraction", "data"), va="bottom",
                color="grey", fontsize=8)
    ax.set_xlabel("horizon N (Ntilde = N/2)")
    ax.set_ylabel("median closed-loop step [µs]")
    ax.set_yscale("log")
    ax.set_title("Double integrator: shift + solve per step")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--N", type=int, nargs="+", default=list(DEFAULT_N))
    parser.add_argument("--backends", nargs="+", default=["daqp", "daqp-fast"])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--label", default="after")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--figure", type=Path, default=FIGURE)
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args(argv)
    data = json.loads(args.results.read_text()) if args.results.exists() else {"runs": {}}
    if not args.plot_only:
        run = measure(args.N, args.backends, args.steps, args.repeat)
        run.update(python=platform.python_version(), cpu=platform.processor() or
                   platform.machine(), load_average=list(os.getloadavg()),
                   affinity=sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                   else None, finished=time.strftime("%Y-%m-%dT%H:%M:%S"),
                   steps=args.steps, repeat=args.repeat)
        previous = data["runs"].get(args.label, {"rows": {}})
        for name, rows in run["rows"].items():  # merge: keep N values measured earlier
            previous["rows"].setdefault(name, {}).update(rows)
        run["rows"] = previous["rows"]
        data["runs"][args.label] = run
        _write_atomic(args.results, lambda tmp: Path(tmp).write_text(json.dumps(data, indent=1)))
    plot(data, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
