"""Time the maximal control invariant set computation (hcmpc.sets.invariant) on 2-D and 3-D cases.

Run: python benchmarks/invariant.py [--repeat R] [--json] [--out FILE]

Every case is computed R times without the cache (fresh each time, cases
interleaved so that machine drift spreads over all of them); the table gives the
median and the largest wall time, the facets and iterations of the result, how
it was found and whether it is the maximal set. The target of issue 15 is
"2-D and 3-D examples with up to ~50 facets converge in <= 10 s"; cases beyond
that size are listed too, marked, so that the limits are visible.

Random cases: A with i.i.d. normal entries scaled to a spectral radius drawn
from U(0.8, 1.4), B normal, X = [-1, 1]^n, U = [-0.5, 0.5]^nu, all from
numpy.random.default_rng(seed) (the generator of tests/sets/test_invariant.py).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from hcmpc import Box, InvariantSetOptions, LinearDynamics, control_invariant_set
from hcmpc._io import atomic_write_text

DT = 0.2
#: target of the issue: cases with at most this many facets must finish within TARGET_S
TARGET_FACETS, TARGET_S = 50, 10.0


def random_system(seed: int, n: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.8, 1.4) / max(abs(np.linalg.eigvals(A)))
    return A, rng.normal(size=(n, nu))


Case = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, InvariantSetOptions]


def cases() -> dict[str, Case]:
    """name -> (A, B, half-widths of X, half-widths of U, options)."""
    default = InvariantSetOptions()
    out = {
        "double integrator (2-D)": (np.array([[1.0, DT], [0.0, 1.0]]),
                                    np.array([[DT**2 / 2], [DT]]), np.array([1.0, 2.0]),
                                    np.array([2.0]), default),
        "triple integrator (3-D)": (np.array([[1.0, DT, DT**2 / 2], [0.0, 1.0, DT],
                                              [0.0, 0.0, 1.0]]),
                                    np.array([[DT**3 / 6], [DT**2 / 2], [DT]]),
                                    np.array([1.0, 2.0, 2.0]), np.array([4.0]), default),
    }
    for seed, n, nu in [(16, 2, 1), (26, 2, 1), (27, 2, 1), (5, 3, 1), (10, 3, 1), (22, 3, 1),
                        (13, 3, 2), (15, 3, 2), (10, 3, 2)]:
        A, B = random_system(seed, n, nu)
        out[f"random {n}-D, nu={nu}, seed {seed}"] = (A, B, np.ones(n), 0.5 * np.ones(nu), default)
    # a system whose iterates keep gaining facets: the budget stops it, an inner set is returned
    A, B = random_system(24, 3, 1)
    out["random 3-D, nu=1, seed 24 (max_facets = 80)"] = (
        A, B, np.ones(3), 0.5 * np.ones(1), InvariantSetOptions(max_facets=80))
    return out


def run(repeat: int) -> dict:
    todo = cases()
    times: dict[str, list[float]] = {name: [] for name in todo}
    last = {}
    for _ in range(repeat):
        for name, (A, B, hx, hu, options) in todo.items():
            start = time.perf_counter()
            result = control_invariant_set(LinearDynamics(A, B), Box(-hx, hx), Box(-hu, hu),
                                           options)
            times[name].append(time.perf_counter() - start)
            last[name] = result
    rows = {}
    for name, result in last.items():
        t = times[name]
        in_scope = result.n_facets <= TARGET_FACETS
        rows[name] = {
            "nx": result.dim, "median_s": statistics.median(t), "max_s": max(t), "runs": len(t),
            "n_facets": result.n_facets, "n_vertices": result.n_vertices,
            "iterations": result.iterations, "method": result.method,
            "converged": result.converged, "maximal": result.maximal, "volume": result.volume,
            "target": (("met" if result.converged and max(t) <= TARGET_S else "not met")
                       if in_scope else f"beyond {TARGET_FACETS} facets"),
        }
    return {
        "results": rows,
        "machine": {"python": platform.python_version(), "processor": platform.processor(),
                    "platform": platform.platform(), "numpy": np.__version__},
    }


def table(data: dict) -> str:
    head = ("| case | nx | facets | iterations | method | maximal | median s | max s | "
            f"≤ {TARGET_S:g} s (≤ {TARGET_FACETS} facets) |")
    lines = [head, "|---|---:|---:|---:|---|---|---:|---:|---|"]
    for name, r in data["results"].items():
        lines.append(f"| {name} | {r['nx']} | {r['n_facets']} | {r['iterations']} | {r['method']} "
                     f"| {'yes' if r['maximal'] else 'no'} | {r['median_s']:.2f} | "
                     f"{r['max_s']:.2f} | {r['target']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "invariant.json"))
    args = parser.parse_args()
    data = run(args.repeat)
    atomic_write_text(args.out, json.dumps(data, indent=2) + "\n")
    print(json.dumps(data, indent=2) if args.json else table(data))


if __name__ == "__main__":
    main()
