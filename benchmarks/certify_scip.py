"""Per-side bounds of the global method against SCIP on the same cells (issue 31, item 5).

    OMP_NUM_THREADS=1 python benchmarks/certify_scip.py [--cells 3] [--N 10] [--doc]
    python benchmarks/certify_scip.py --from-json --doc     # re-render the stored results

The hard 4-D instance of ``benchmarks/certify_hard.py`` (``hard_instance(4, 3)``) at
``(N, 2)``: its cells (the regions of :func:`hcmpc.certificates.bounds.partition.explore`,
one group of nodes at a time) and, per ratio and side the certificates read, the
``--cells`` cells away from the origin whose vertices attain the most extreme ratio (the
cells that decide the side). On each, the same problem is solved twice:

* **hcmpc**: :func:`~hcmpc.certificates.bounds.bernstein.bound_sup` (``bound_inf``) over the
  cell's simplices, the cell's own vertices as the only witness (no seed from elsewhere),
  the default tolerance; the time is the best of three calls.
* **SCIP** (``pyscipopt``, the optional ``scip`` extra; the section says so when it is
  absent): Dinkelbach's method, ``t <- r(x*)`` with ``x*`` a global maximiser of
  ``q1 - t q2`` over the cell (a nonconvex QP with the cell's rows), from the ratio at the
  cell's Chebyshev centre, until SCIP's dual bound of ``max q1 - t q2`` is at most
  ``tol * q2(x*)``; SCIP works in floating point (feasibility tolerance 1e-6 here), so its
  value is proven up to that tolerance. The time is the sum of its solves.

Both give the ratio's extreme over the cell: the table shows each value, the difference
and the time ratio. Results go to ``benchmarks/results/certify_scip.json``; ``--doc`` also
rewrites the section "Per-side bounds against SCIP (issue 31)" of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "certify_scip.json"
HEADING = "## Per-side bounds against SCIP (issue 31)"
REQUESTED = ("rdp", "implicit_alpha", "implicit_omega")


def _cells(N: int) -> list[tuple[str, str, object, np.ndarray, np.ndarray]]:
    """``(ratio, side, leaf, P1, P2)`` of every cell of the instance, per requested side."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from certify_hard import hard_instance

    from hcmpc.certificates.bounds.laws import CellEvaluation
    from hcmpc.certificates.bounds.partition import explore
    from hcmpc.certificates.bounds.units import _chain
    from hcmpc.certificates.evidence.global_ import GlobalBudget, _context
    from hcmpc.certificates.formulas.ratios import ratio_set, sides

    problem = hard_instance(4, 3).with_horizons(N, 2)
    ratios = {k: v for k, v in ratio_set(N, 2, baseline=False).items() if k in REQUESTED}
    ctx = _context(problem, ratios, GlobalBudget(), time.time() + 3600)
    out = []
    for group_nodes, names in ctx.groups:
        part = explore(*ctx.parts[0], _chain(ctx, group_nodes))
        for name in names:
            for leaf in part.leaves:
                if leaf.contains_origin:
                    continue  # the ratio is constant along rays there: Dinkelbach stalls at 0
                f1, f2 = ratios[name](CellEvaluation(N, 2, leaf.laws))
                for side in sides(name):
                    out.append((name, side, leaf, f1.P, f2.P))
    return out


def _ratio(P1: np.ndarray, P2: np.ndarray, x: np.ndarray) -> float:
    z = np.append(x, 1.0)
    return float(z @ P1 @ z) / float(z @ P2 @ z)


def _hcmpc(leaf, P1: np.ndarray, P2: np.ndarray, side: str, tol: float) -> tuple[float, bool, float]:
    """hcmpc's bound of the side over the cell, whether proven, and the best of 3 times."""
    from hcmpc.certificates.bounds.bernstein import bound_inf, bound_sup

    simplices = leaf.simplices()
    Z = np.array([np.column_stack([s, np.ones(s.shape[0])]) for s in simplices])
    n = Z.shape[0]
    fn = bound_sup if side == "sup" else bound_inf
    best, bound = np.inf, None
    for _ in range(3):
        start = time.perf_counter()
        bound = fn(Z, np.repeat(P1[None], n, 0), np.repeat(P2[None], n, 0), tol, 200_000)
        best = min(best, time.perf_counter() - start)
    return float(bound.value), bool(bound.proven), best


def _scip(leaf, P1: np.ndarray, P2: np.ndarray, side: str, tol: float,
          time_limit: float = 30.0) -> tuple[float, float, int, float, str]:
    """SCIP's Dinkelbach value of the side, its last dual gap, solves, seconds, last status."""
    from pyscipopt import Model, quicksum

    from hcmpc.certificates.bounds.geometry import chebyshev

    sign = 1.0 if side == "sup" else -1.0
    H, h = leaf.H, leaf.h
    lo, hi = leaf.vertices.min(axis=0), leaf.vertices.max(axis=0)
    centre, _ = chebyshev(H, h)
    t = sign * _ratio(P1, P2, centre)
    spent, solves, gap, status = 0.0, 0, np.inf, ""
    for _ in range(30):
        C = sign * P1 - t * P2
        m = Model()
        m.hideOutput()
        m.setParam("limits/time", max(1.0, time_limit - spent))
        m.setParam("numerics/feastol", 1e-6)
        x = [m.addVar(lb=float(lo[i]), ub=float(hi[i])) for i in range(H.shape[1])]
        s = m.addVar(lb=None, ub=None)
        for row, rhs in zip(H, h):
            m.addCons(quicksum(float(a) * xi for a, xi in zip(row, x)) <= float(rhs))
        z = x + [1.0]
        m.addCons(s <= quicksum(float(C[i, j]) * z[i] * z[j]
                                for i in range(len(z)) for j in range(len(z))))
        m.setObjective(s, "maximize")
        start = time.perf_counter()
        m.optimize()
        spent += time.perf_counter() - start
        solves += 1
        status = str(m.getStatus())
        xs = np.array([m.getVal(v) for v in x])
        z = np.append(xs, 1.0)
        gap = float(m.getDualbound())
        if gap <= tol * float(z @ P2 @ z) or spent >= time_limit:
            break
        t = sign * _ratio(P1, P2, xs)
    return sign * t, gap, solves, spent, status


def run(cells: int, N: int) -> dict:
    from run_all import run_record

    load_before = list(os.getloadavg())
    try:
        import pyscipopt
        scip_version = pyscipopt.__version__
    except ImportError:
        scip_version = None
    tol = 1e-6
    everything = _cells(N)
    rows = []
    for name, side in sorted({(n, s) for n, s, *_ in everything}):
        mine = [(leaf, P1, P2) for n, s, leaf, P1, P2 in everything if (n, s) == (name, side)]
        sign = 1.0 if side == "sup" else -1.0

        def extreme(item, sign=sign):
            leaf, P1, P2 = item
            return max(sign * _ratio(P1, P2, v) for v in leaf.vertices)

        for leaf, P1, P2 in sorted(mine, key=extreme, reverse=True)[:cells]:
            value, proven, seconds = _hcmpc(leaf, P1, P2, side, tol)
            row = {"ratio": name, "side": side, "vertices": int(leaf.vertices.shape[0]),
                   "simplices": len(leaf.simplices()), "hcmpc": value, "proven": proven,
                   "hcmpc_s": seconds}
            if scip_version is not None:
                s_value, gap, solves, s_seconds, status = _scip(leaf, P1, P2, side, tol)
                row.update(scip=s_value, scip_gap=gap, scip_solves=solves, scip_s=s_seconds,
                           scip_status=status,
                           difference=abs(s_value - value), slower=s_seconds / seconds)
            rows.append(row)
    return {"N": N, "Ntilde": 2, "instance": "hard_instance(4, 3)", "tolerance": tol,
            "scip": scip_version, "rows": rows,
            **run_record(load_before)}


def section(r: dict) -> str:
    """The Markdown section of ``docs/benchmarks.md`` for the result ``r``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import run_conditions

    lines = [HEADING, "",
             (run_conditions(r, "certify_scip", "the time ratios of one run") + " The 4-D "
              f"instance `{r['instance']}` of `certify_hard.py` at `(N, Ñ) = ({r['N']}, "
              f"{r['Ntilde']})`; per ratio and side the cells whose vertices attain the most "
              "extreme ratio, each bounded by hcmpc (Bernstein branch and bound with the "
              f"tangent-plane proofs, tolerance {r['tolerance']:g}, best of 3) and by SCIP "
              "(Dinkelbach over global nonconvex QPs, proven up to its feasibility "
              "tolerance 1e-6)."), ""]
    if r["scip"] is None:
        lines += [("SCIP (`pyscipopt`, the `scip` extra) was not installed for this run: "
                   "only hcmpc's side is shown."), ""]
    head = "| ratio | side | vertices | simplices | hcmpc bound | proven | hcmpc ms |"
    rule = "|---|---|---:|---:|---:|---|---:|"
    if r["scip"] is not None:
        head += " SCIP value | SCIP solves | SCIP ms | difference | SCIP / hcmpc time |"
        rule += "---:|---:|---:|---:|---:|"
    lines += [head, rule]
    for row in r["rows"]:
        line = (f"| {row['ratio']} | {row['side']} | {row['vertices']} | {row['simplices']} | "
                f"{row['hcmpc']:.9g} | {'yes' if row['proven'] else 'no'} | "
                f"{1e3 * row['hcmpc_s']:.2f} |")
        if r["scip"] is not None:
            line += (f" {row['scip']:.9g} | {row['scip_solves']} | {1e3 * row['scip_s']:.0f} | "
                     f"{row['difference']:.1e} | {row['slower']:.0f}x |")
        lines.append(line)
    if r["scip"] is not None:
        proven = [row for row in r["rows"] if row["proven"]]
        open_ = [row for row in r["rows"] if not row["proven"]]
        slower = [row["slower"] for row in proven]
        text = ("Difference: `|SCIP value - hcmpc bound|`. " if not proven else
                (f"Difference: `|SCIP value - hcmpc bound|`. On the {len(proven)} sides hcmpc "
                 f"proves, SCIP {r['scip']} agrees within "
                 f"{max(row['difference'] for row in proven):.1e} (tolerance "
                 f"{r['tolerance']:g}) and takes {min(slower):.0f}-{max(slower):.0f}x hcmpc's "
                 f"time (median {float(np.median(slower)):.0f}x)."))
        for row in open_:
            text += (f" On `{row['ratio']}` {row['side']} hcmpc's budget ran out on this cell "
                     f"alone (no witness from other cells, bound {row['hcmpc']:.9g}, "
                     f"{1e3 * row['hcmpc_s']:.0f} ms); SCIP needed {row['scip_solves']} solves "
                     f"and {row['scip_s']:.1f} s for {row['scip']:.9g} (last status "
                     f"{row.get('scip_status', '?')}, dual bound of `max q1 - t q2` "
                     f"{row['scip_gap']:.1e}).")
        lines += ["", text]
    return "\n".join(lines) + "\n"


def main() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run_all import section_main

    section_main(__doc__.splitlines()[0], RESULTS, HEADING, run, section, {"cells": 3, "N": 10})


if __name__ == "__main__":
    main()
