"""Two-sided bound V/alpha >= J >= V/(1-omega) on random certified LQ instances.

Run: python benchmarks/random_bounds.py [--instances 1000] [--seed 0]
Random scalar systems with box sets (X1 control invariant by construction) are certified
exactly a priori; for every admissible (alpha, omega) pair, closed loops from three states
of X1 are simulated and the bound is checked. Prints the number of instances, certified
pairs, closed loops checked and violations (expected: 0), and certification errors
(instances whose tail set X2 makes an auxiliary problem infeasible on part of its range are
certified without Theorem 1; errors count only exceptions). tests/certificates/test_properties.py
runs the same check on a small hypothesis-driven sample in CI.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hcmpc import HCMPC, Box, HCMPCError, HCMPCProblem, LinearDynamics, QuadraticCost, simulate
from hcmpc.certificates import certify

PAIRS = [("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit")]


def random_problem(rng: np.random.Generator) -> HCMPCProblem:
    a, b = rng.uniform(0.6, 1.8), rng.uniform(0.5, 2.0)
    x1 = rng.uniform(1.0, 5.0)
    u_max = max(0.5, abs(a - 1.0) * x1 / b) * rng.uniform(1.05, 2.0)
    N = int(rng.integers(3, 9))
    Nt = int(rng.integers(2, N))
    return HCMPCProblem(LinearDynamics([[a]], [[b]]),
                        QuadraticCost([[rng.uniform(0.2, 5.0)]], [[rng.uniform(0.1, 20.0)]]),
                        Box([-u_max], [u_max]), Box([-x1], [x1]),
                        Box([-rng.uniform(1.2, 4.0) * x1], [rng.uniform(1.2, 4.0) * x1]), N, Nt)


def run(instances: int = 1000, seed: int = 0) -> dict:
    """Certify ``instances`` random problems and check their closed loops; returns the counts."""
    rng = np.random.default_rng(seed)
    certified = loops = violations = errors = 0
    start = time.perf_counter()
    for _ in range(instances):
        problem = random_problem(rng)
        mpc = HCMPC(problem)
        try:
            report = certify(mpc, baseline=False, simulate=False)
        except HCMPCError:
            errors += 1
            continue
        x1 = float(problem.X1.upper[0])
        for a_name, o_name in PAIRS:
            a, o = report[a_name], report[o_name]
            if not (a.admissible and o.admissible):
                continue
            certified += 1
            if a.value > 1 - o.value + 1e-9:
                violations += 1
            for x0 in (x1, -0.6 * x1, 0.25 * x1):
                run_ = simulate(mpc, [x0], 400, tol=1e-9)
                V, J = run_.values[0], run_.closed_loop_cost
                loops += 1
                if not (V / a.value >= J * (1 - 1e-7) and J >= V / (1 - o.value) * (1 - 1e-7)):
                    violations += 1
    return {"instances": instances, "seed": seed, "certified_pairs": certified,
            "closed_loops": loops, "violations": violations, "certification_errors": errors,
            "wall_s": round(time.perf_counter() - start, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--instances", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = run(args.instances, args.seed)
    print(f"instances {out['instances']}  certified pairs {out['certified_pairs']}  closed loops "
          f"{out['closed_loops']}  violations {out['violations']}  certification errors "
          f"{out['certification_errors']}  ({out['wall_s']} s)")


if __name__ == "__main__":
    main()
