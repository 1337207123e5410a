"""Run every hcmpc benchmark and write docs/benchmarks.md.

    taskset -c 1 .venv/bin/python benchmarks/run_all.py            # all three, 100 steps x 3
    .venv/bin/python benchmarks/run_all.py --from-json benchmarks/results/latest.json

Runs :func:`hcmpc.bench.run` for the quadrotor, the double integrator and the
scalar example in this one process, stores the raw results in
``benchmarks/results/latest.json`` and renders ``docs/benchmarks.md``: the
machine, the issue's targets, every row with its ratios against do-mpc and
plain CasADi + IPOPT (medians, same process), and a comparison with Table 1 of
the paper.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "latest.json"
DOC = ROOT / "docs" / "benchmarks.md"
NAMES = ("quadrotor", "double-integrator", "scalar")
#: certification benchmarks (benchmarks/certify_scalar.py, benchmarks/random_bounds.py)
EXTRAS = ("certification", "random-bounds")


def _f(v, spec: str = ".3f") -> str:
    if v is None:
        return "–"
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def _variant_rows(res: dict, label: str, multi: bool) -> dict:
    out = {}
    for row, m in res["results"].items():
        out[row] = m.get("variants", {}).get(label, m) if multi else m
    return out


def _ok(flag: bool) -> str:
    return "met" if flag else "**not met**"


def _targets_quadrotor(res: dict) -> list[str]:
    labels = list(res["variants"])
    lines = ["| target | " + " | ".join(labels) + " |",
             "|---|" + "---|" * len(labels)]

    def cells(fn) -> str:
        vals = []
        for lbl in labels:
            rows = _variant_rows(res, lbl, True)
            try:
                vals.append(fn(rows))
            except (KeyError, TypeError):
                vals.append("–")
        return " | ".join(vals)

    def sqp(rows, key):
        return rows["hcmpc-sqp"][key]

    lines.append("| converged (`hcmpc-sqp`) median ≤ 1.0 ms | " + cells(
        lambda r: f"{sqp(r, 'median_ms'):.3f} ms {_ok(sqp(r, 'median_ms') <= 1.0)}") + " |")
    lines.append("| converged max ≤ 3 ms after step 0 | " + cells(
        lambda r: f"{sqp(r, 'max_ms'):.2f} ms {_ok(sqp(r, 'max_ms') <= 3.0)}") + " |")
    lines.append("| (converged 95th percentile) | " + cells(
        lambda r: f"{sqp(r, 'p95_ms'):.2f} ms") + " |")
    lines.append("| converged J = IPOPT J (tol 1e-10) within 1e-7 | " + cells(
        lambda r: f"{sqp(r, 'rel_cost_vs_hcmpc_ipopt'):+.1e} "
                  f"{_ok(abs(sqp(r, 'rel_cost_vs_hcmpc_ipopt')) <= 1e-7)}") + " |")
    lines.append("| converged ≥ 30× do-mpc (medians) | " + cells(
        lambda r: f"{sqp(r, 'speedup_vs_do_mpc'):.1f}× {_ok(sqp(r, 'speedup_vs_do_mpc') >= 30)}")
        + " |")
    lines.append("| converged: constraints hold on closed-loop states | " + cells(
        lambda r: f"viol {sqp(r, 'max_violation'):.1e} {_ok(sqp(r, 'max_violation') <= 1e-6)}")
        + " |")
    lines.append("| (`hcmpc-fatrop` median / J vs IPOPT) | " + cells(
        lambda r: f"{r['hcmpc-fatrop']['median_ms']:.2f} ms / "
                  f"{r['hcmpc-fatrop']['rel_cost_vs_hcmpc_ipopt']:+.1e}") + " |")

    def rti(rows, key):
        return rows["hcmpc-rti"][key]

    lines.append("| RTI (`hcmpc-rti`) median ≤ 1 ms | " + cells(
        lambda r: f"{rti(r, 'median_ms'):.2f} ms {_ok(rti(r, 'median_ms') <= 1)}") + " |")
    lines.append("| (RTI 95th percentile / max) | " + cells(
        lambda r: f"{rti(r, 'p95_ms'):.2f} / {rti(r, 'max_ms'):.2f} ms") + " |")
    lines.append("| RTI violation ≤ 1e-5 | " + cells(
        lambda r: f"{rti(r, 'max_violation'):.1e} {_ok(rti(r, 'max_violation') <= 1e-5)}") + " |")

    def rti_gap(rows):
        J, Jc = rows["hcmpc-rti"]["closed_loop_cost"], rows["hcmpc-sqp"]["closed_loop_cost"]
        gap = (J - Jc) / Jc
        return f"{gap:+.1e} {_ok(abs(gap) <= 1e-3)}"

    lines.append("| RTI J within 0.1 % of converged J | " + cells(rti_gap) + " |")
    return lines


def _rows_table(res: dict, label: str, multi: bool) -> list[str]:
    rows = _variant_rows(res, label, multi)
    head = ("| method | median ms | mean ms | max ms | step 0 ms | closed-loop J | "
            "ΔJ/J vs hcmpc-ipopt | max viol | iters | ÷ do-mpc | ÷ casadi-ipopt | build s |")
    lines = [head, "|---|" + "---:|" * 11]
    for row, m in rows.items():
        if m.get("median_ms") is None:
            lines.append(f"| `{row}` | error: {m.get('error', 'not run')} |" + " |" * 10)
            continue
        lines.append(
            f"| `{row}` | {_f(m['median_ms'])} | {_f(m['mean_ms'])} | {_f(m['max_ms'])} | "
            f"{_f(m['step0_ms'], '.1f')} | {_f(m['closed_loop_cost'], '.6f')} | "
            f"{_f(m.get('rel_cost_vs_hcmpc_ipopt'), '+.1e')} | {_f(m['max_violation'], '.1e')} | "
            f"{_f(m['mean_iterations'], '.1f')} | {_f(m.get('speedup_vs_do_mpc'), '.1f')}× | "
            f"{_f(m.get('speedup_vs_casadi_ipopt'), '.1f')}× | {_f(m.get('build_s'), '.1f')} |"
        )
    return lines


def _table1(res: dict) -> list[str]:
    paper = res["paper_table1"]
    lines = [("| N-Ñ | paper avg ms | paper max ms | paper J | `hcmpc-sqp` avg / max ms | "
             "`hcmpc-rti` avg / max ms | `casadi-ipopt` avg / max ms | `do-mpc` avg / max ms | "
             "our J (sqp) |"),
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, p in paper.items():
        rows = _variant_rows(res, label, True)

        def am(row, rows=rows):
            m = rows.get(row, {})
            if m.get("mean_ms") is None:
                return "–"
            return f"{m['mean_ms']:.2f} / {m['max_ms']:.2f}"

        name = "MPC (full)" if label == "full" else label.split("=")[1]
        lines.append(
            f"| {name} | {p['mean_ms']:.3f} | {p['max_ms']:.3f} | {p['closed_loop_cost']:.3f} | "
            f"{am('hcmpc-sqp')} | {am('hcmpc-rti')} | {am('casadi-ipopt')} | {am('do-mpc')} | "
            f"{_f(rows.get('hcmpc-sqp', {}).get('closed_loop_cost'), '.3f')} |")
    return lines


def _certification(all_results: dict) -> list[str]:
    lines: list[str] = []
    cert = all_results.get("certification")
    if cert:
        lines += ["## Exact a priori certification (scalar example)", "",
                  "`benchmarks/certify_scalar.py`: one (N, Ntilde) pair, every certificate "
                  "(RDP, implicit, Theorems 1-2, Proposition 4, LCSS baseline), solver "
                  "construction included; target <= 0.2 s.", "",
                  "| pair | median s | max s | runs |", "|---|---:|---:|---:|"]
        for pair, row in cert["results"].items():
            lines.append(f"| {pair} | {row['median_s']:.3f} | {row['max_s']:.3f} | {row['runs']} |")
        lines.append("")
    rb = all_results.get("random-bounds")
    if rb:
        lines += ["## Two-sided bound on random certified LQ instances", "",
                  "`benchmarks/random_bounds.py`: random scalar systems with box sets, exact a "
                  "priori certificates, closed loops from three states of X1 for every admissible "
                  "(alpha, omega) pair; a violation is any V/alpha < J or J < V/(1-omega) (relative "
                  "slack 1e-7) or alpha > 1 - omega.", "",
                  f"* instances {rb['instances']}, certified pairs {rb['certified_pairs']}, closed "
                  f"loops {rb['closed_loops']}, **violations {rb['violations']}**, certification "
                  f"errors {rb['certification_errors']} ({rb['wall_s']} s)", ""]
    return lines


def render(all_results: dict) -> str:
    first = all_results.get("quadrotor", next(iter(all_results.values())))
    mach = first["machine"]
    v = mach["versions"]
    out = [
        "# Benchmarks",
        "",
        ("Generated by `benchmarks/run_all.py` (raw data: `benchmarks/results/latest.json`). "
        "Reproduce with"),
        "",
        "```",
        "taskset -c 1 .venv/bin/python benchmarks/run_all.py",
        "```",
        "",
        "or one benchmark with `hcmpc bench quadrotor --steps 100 --repeat 3 [--json]`.",
        "",
        "## Machine",
        "",
        (f"* CPU: {mach['cpu']}, {mach['cores']} cores (affinity {mach['affinity']}), "
        f"{mach['platform']}"),
        (f"* Python {mach['python']}, CasADi {v.get('casadi')}, NumPy {v.get('numpy')}, "
        f"DAQP {v.get('daqp')}, OSQP {v.get('osqp')}, do-mpc {v.get('do_mpc')}, "
        f"C compiler `{mach['c_compiler']}` (kernels built with `-O2 -march=native`)"),
        "* Load average when each benchmark started / ended: " + "; ".join(
            f"{n}: {r['machine'].get('load_average')} / {r['machine'].get('load_average_end')}"
            for n, r in all_results.items() if n in NAMES),
        "* Peak resident memory of the benchmark process: " + ", ".join(
            f"{n} {r['peak_rss_mb']} MB" for n, r in all_results.items() if n in NAMES)
        + " (``ru_maxrss``, cumulative over the run; CasADi, IPOPT, do-mpc and all compiled "
          "libraries loaded)",
        "",
        ("The machine is a 2-core VM shared with other jobs; the load average above says how "
        "busy it was. All rows of one benchmark run in the same process, interleaved "
        "(round-robin over the methods for every repeat, order rotated between repeats), so "
        "the ratios between rows are more reliable than the absolute times."),
        "",
        "## Method",
        "",
        f"* {first['settings']['timing']}.",
        ("* Each closed loop starts at the example's `x0`; the plant is the model; every "
        "method warm-starts from its previous solution shifted by one stage "
        "(`hcmpc.closed_loop.shift` for the hcmpc rows; the same shift written by hand for "
        "`casadi-ipopt` and `do-mpc`)."),
        ("* `hcmpc-<backend>` rows go through `BuiltSolver.solve` with the warm start. "
        "`hcmpc-rti` is the real-time iteration: one Gauss-Newton QP (HPIPM) per step after a "
        "converged IPOPT solve at step 0; its values are those of the RTI iterate, not of a "
        "converged optimum."),
        ("* `casadi-ipopt`: `casadi.Opti` multiple shooting, IPOPT with default options "
        "(only printing off). `do-mpc`: `do_mpc.controller.MPC` with a discrete model and its "
        "default IPOPT; the constraint set is applied only to x_1 .. x_{N-Ñ+1} by editing its "
        "NLP between `prepare_nlp()` and `create_nlp()`, and the previous solution is shifted "
        "before each step."),
        ("* Closed-loop cost J = Σ_k l(x_k, u_k) over all steps; violation = largest violation "
        "of the near-term set X1 (and U) by the closed-loop states and inputs."),
        ("* ÷ do-mpc and ÷ casadi-ipopt are speed-ups: the peer's median step time divided by "
        "the row's (same process)."),
        "",
    ]
    if "quadrotor" in all_results:
        res = all_results["quadrotor"]
        out += ["## Quadrotor (N = 17, 100 steps from the paper's x0)", "",
                "### Targets of the issue", ""]
        out += _targets_quadrotor(res)
        out += ["", "### Comparison with Table 1 of the paper", "",
                ("The paper does not give its mass, inertia, weights or input bounds; hcmpc's "
                "choices (see `hcmpc.examples.quadrotor`) give a different closed-loop cost J, "
                "so compare the times, not J. The paper's times come from its own machine and "
                "solver set-up."), ""]
        out += _table1(res)
        for label, meta in res["variants"].items():
            out += ["", f"### {label}: {meta['description']}", ""]
            out += _rows_table(res, label, True)
    if "double-integrator" in all_results:
        res = all_results["double-integrator"]
        label = next(iter(res["variants"]))
        out += ["", f"## Double integrator ({res['variants'][label]['description']})", ""]
        rows = res["results"]
        for row in ("hcmpc-daqp", "hcmpc-daqp-fast"):
            if rows.get(row, {}).get("median_ms") is not None:
                med = rows[row]["median_ms"] * 1e3
                out.append(f"* `{row}`: median {med:.1f} µs per step (target ≤ 30 µs: "
                           f"{_ok(med <= 30)})")
        out += [""]
        out += _rows_table(res, label, False)
    if "scalar" in all_results:
        res = all_results["scalar"]
        label = next(iter(res["variants"]))
        out += ["", f"## Scalar example ({res['variants'][label]['description']})", ""]
        out += _rows_table(res, label, False)
    out += [
        "",
        "## Notes",
        "",
        ("* `hcmpc-sqp` is the compiled Gauss-Newton SQP (`hcmpc.solvers.sqp`): KKT tolerance "
        "1e-10, QPs by a structured active set on Riccati recursions warm-started from the "
        "shifted multipliers (HPIPM as the QP fallback, IPOPT as the converged fallback: "
        "`sqp-fallback` raw statuses, none unless stated); step 0 starts from x0 held with zero "
        "input."),
        ("* `hcmpc-fatrop` stops at fatrop's `tol = 1e-6` (tighter tolerances make fatrop stall "
        "in inertia correction near the optimum of the quadrotor problem), so its closed-loop "
        "cost sits about 1e-7 above IPOPT's at 1e-10; its inputs are clipped to U and its "
        "states are the exact rollout of its inputs, as for every backend."),
        ("* `hcmpc-rti` linearises once per step; with only x_1..x_4 constrained (N-Ñ = 3) the "
        "obstacle constraint switches on and off along the horizon and one SQP step per sample "
        "costs a few 1e-4 in closed loop and a violation of about 1e-6 (linearisation error). "
        "HPIPM solves each QP to residuals of 1e-6. A step whose QP fails falls back to a "
        "converged IPOPT solve (`converged_fallbacks` in the JSON; 0 unless stated)."),
        ("* `hcmpc-ipopt` is hcmpc's reference backend (IPOPT at tol 1e-10, expanded SX graph, no "
        "multiplier warm start), not a tuned configuration; `hcmpc-ipopt-compiled` is the same "
        "with the compiled stage-wise derivatives and IPOPT's warm-start options."),
        ("* Maximum step times on this shared VM depend on interference from other "
         "processes and vary from run to run (a single slow step sets them); the 95th "
         "percentile is given beside them in the targets table and as `p95_ms` in the JSON."),
        ("* Step 0 is a cold start for every row (for `hcmpc-rti` a converged IPOPT solve); "
        "compile times are in `build s` (0 when the kernels came from the on-disk cache, "
        "`~/.cache/hcmpc` or `$HCMPC_CACHE_DIR`)."),
        ("* `hcmpc-daqp-fast` is `hcmpc-daqp` with one persistent `daqp.Model` workspace "
        "(each solve only updates the linear term and the right-hand side) and states from "
        "the condensed prediction matrices. `hcmpc-daqp` took about 143 µs per double-"
        "integrator step before its trajectory was vectorised too (then the N model and cost "
        "calls of `BuiltSolver.rollout` dominated; the DAQP solve itself is about 13 µs)."),
        "",
        f"_Finished {first.get('finished', '')} (UTC)._",
        "",
    ]
    return "\n".join(out + _certification(all_results))


def _sections(text: str) -> list[tuple[str, str]]:
    """``(heading, body)`` for each ``## `` section of a Markdown page (the preamble: "")."""
    parts = re.split(r"(?m)^(?=## )", text)
    return [(part.splitlines()[0] if part.startswith("## ") else "", part) for part in parts]


def keep_other_sections(generated: str, existing: str) -> str:
    """``generated`` followed by the sections of ``existing`` it does not produce itself."""
    ours = {heading for heading, _ in _sections(generated)}
    kept = [body for heading, body in _sections(existing) if heading and heading not in ours]
    return generated.rstrip("\n") + "\n\n" + "".join(kept) if kept else generated


def run_record(load_before: list[float]) -> dict:
    """What a one-section benchmark's result records of its run: the machine (with its BLAS
    threads and the load average before and after) and the date."""
    import os

    from hcmpc.bench._machine import machine_with_threads

    return {"machine": {**machine_with_threads(), "load_before": load_before,
                        "load_after": list(os.getloadavg())},
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def run_conditions(r: dict, script: str, compare: str) -> str:
    """The sentence that opens a one-section benchmark's text: script, raw data, date, machine,
    load and threads of the run ``r`` (``compare``: what to compare, e.g. "the ratios of one
    run")."""
    m = r["machine"]
    return (f"`benchmarks/{script}.py` (raw data: `benchmarks/results/{script}.json`), one "
            f"run, {r['date']}, {m['cpu']} ({m['cores']} cores shared with other jobs; load "
            f"average {m['load_before'][0]:.1f} when the run started, "
            f"{m['load_after'][0]:.1f} when it ended: compare {compare}, not absolute times), "
            f"BLAS threads {m['blas_threads'] or 'none loaded'}, "
            f"`OMP_NUM_THREADS={m['thread_variables']['OMP_NUM_THREADS']}`.")


def replace_section(doc: Path, heading: str, text: str) -> None:
    """Write ``text`` into ``doc`` as its section ``heading`` (last), the others kept."""
    parts = [body for name, body in _sections(doc.read_text()) if name != heading]
    doc.write_text("".join(parts).rstrip("\n") + "\n\n" + text)


def section_main(description: str, results: Path, heading: str, run, section,
                 options: dict[str, int]) -> None:
    """The command line of a benchmark that writes one section of docs/benchmarks.md.

    ``options``: integer flags and their defaults, passed to ``run`` as keywords;
    ``--doc`` rewrites the section, ``--from-json`` renders the stored results.
    """
    parser = argparse.ArgumentParser(description=description)
    for name, default in options.items():
        parser.add_argument(f"--{name}", type=int, default=default)
    parser.add_argument("--doc", action="store_true", help="rewrite its docs/benchmarks.md section")
    parser.add_argument("--from-json", action="store_true",
                        help="render the stored results (with --doc: into the page), no run")
    args = parser.parse_args()
    if args.from_json:
        r = json.loads(results.read_text())
    else:
        r = run(**{name: getattr(args, name) for name in options})
        results.parent.mkdir(parents=True, exist_ok=True)
        results.write_text(json.dumps(r, indent=2) + "\n")
    text = section(r)
    print(text)
    if args.doc:
        replace_section(DOC, heading, text)
        print(f"wrote {DOC}")
    if not args.from_json:
        print(f"wrote {results}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", choices=NAMES + EXTRAS, action="append", help="run only these")
    parser.add_argument("--instances", type=int, default=1000,
                        help="random certified instances for random-bounds")
    parser.add_argument("--from-json", type=Path, help="render docs from stored results")
    parser.add_argument("--doc", type=Path, default=DOC)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    if args.from_json:
        all_results = json.loads(args.from_json.read_text())
    else:
        import hcmpc.bench

        all_results = {}
        if args.only and RESULTS.exists():  # keep the stored results of the others
            all_results = json.loads(RESULTS.read_text())
        sys.path.insert(0, str(ROOT / "benchmarks"))
        import certify_scalar
        import random_bounds

        for name in args.only or NAMES + EXTRAS:
            start = time.perf_counter()
            if name == "certification":
                all_results[name] = certify_scalar.run(repeat=5)
            elif name == "random-bounds":
                all_results[name] = random_bounds.run(args.instances)
            else:
                all_results[name] = hcmpc.bench.run(name, steps=args.steps, repeat=args.repeat)
            logging.getLogger("benchmarks").info("%s done in %.0f s", name,
                                                 time.perf_counter() - start)
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(all_results, indent=1, allow_nan=False) + "\n")
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    text = render(all_results)
    if args.doc.exists():  # the sections other benchmarks wrote (invariant sets, sweeps, ...)
        text = keep_other_sections(text, args.doc.read_text())
    args.doc.write_text(text)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
