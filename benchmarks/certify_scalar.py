"""Time the exact a priori certification of scalar (N, Ntilde) pairs (all certificates).

Run: python benchmarks/certify_scalar.py [--repeat R] [--json]
Each pair is certified with every certificate (RDP, implicit, Theorems 1-2 with sigmas,
Proposition 4 holdability, the LCSS baseline); medians over R repeats, with a fresh
controller each time so that solver construction is included.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from hcmpc import HCMPC
from hcmpc.certificates import certify
from hcmpc.examples import scalar

PAIRS = [(5, 3), (6, 3), (9, 4), (11, 4)]
SIGMAS = (0.42, 0.99, 0.65, 0.99)


def run(repeat: int) -> dict:
    results = {}
    for _ in range(repeat):
        for N, Nt in PAIRS:  # interleaved so machine drift spreads over all pairs
            start = time.perf_counter()
            mpc = HCMPC(scalar.problem(N, Nt))
            certify(mpc, sigma=SIGMAS, epsilon=5.0, simulate=False)
            results.setdefault(f"({N},{Nt})", []).append(time.perf_counter() - start)
    return {
        "results": {k: {"median_s": statistics.median(v), "max_s": max(v), "runs": len(v)}
                    for k, v in results.items()},
        "machine": {"python": platform.python_version(), "processor": platform.processor(),
                    "platform": platform.platform()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    out = run(args.repeat)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for name, row in out["results"].items():
        print(f"{name:>8}  median {row['median_s'] * 1e3:7.1f} ms   max {row['max_s'] * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
