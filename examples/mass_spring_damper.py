"""Mass-spring-damper from python-control: discretise, simulate, certify, tabulate.

Run:  python examples/mass_spring_damper.py [--steps 300] [--plot msd.png]

The continuous-time system ``control.ss(A, B, C, D)`` is discretised with an explicit sample
time and method (zero-order hold, dt = 0.1 s); the sample time is kept, so the closed loop
has a time axis in seconds. X1 is a polytope that is control invariant under |u| <= 2, so
the a priori certificates are proven over X1 (the global method, any dimension).
The same problem is examples/mass_spring_damper.toml.
"""

import argparse

import control
import numpy as np

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, Polytope, QuadraticCost, simulate
from hcmpc.certificates import CertifyOptions, certify

MASS, STIFFNESS, DAMPING = 1.0, 2.0, 0.4


def problem() -> HCMPCProblem:
    """The mass-spring-damper HC-MPC problem of examples/mass_spring_damper.toml."""
    A = [[0.0, 1.0], [-STIFFNESS / MASS, -DAMPING / MASS]]
    B = [[0.0], [1.0 / MASS]]
    plant = control.ss(A, B, np.eye(2), np.zeros((2, 1)))          # continuous time
    dynamics = LinearDynamics.from_statespace(plant, dt=0.1, method="zoh")
    H = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0], [-1.0, -1.0],
         [1.0, 0.1], [-1.0, -0.1]]
    h = [1.0, 1.0, 1.5, 1.5, 1.5, 1.5, 1.02, 1.02]
    return HCMPCProblem(
        dynamics=dynamics,
        cost=QuadraticCost(Q=[1.0, 0.1], R=0.1),
        inputs=Box([-2.0], [2.0]),
        X1=Polytope(H, h),
        X2=Box([-2.0, -2.0], [2.0, 2.0]),
        N=10, Ntilde=4,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="closed-loop steps (default 300)")
    parser.add_argument("--plot", default=None, help="write a figure of the closed loop here")
    args = parser.parse_args()

    mpc = HCMPC(problem())                       # DAQP: a linear-quadratic problem
    x0 = [0.9, -0.5]
    run = simulate(mpc, x0, args.steps)
    frame = run.to_dataframe()                   # needs pandas
    print(frame[["time", "x[0]", "x[1]", "u[0]", "stage_cost"]].head(5).to_string(index=False))
    print(f"J = {run.closed_loop_cost:.6f} over {run.times[-1]:.1f} s")

    report = certify(mpc, CertifyOptions(sigma="auto", steps=args.steps), x0=x0)
    alpha, omega = report["alpha_implicit"], report["omega_implicit"]
    # global method: the true value lies between the proven safe side and the attained witness
    print(f"alpha_implicit in [{alpha.value:.6f}, {alpha.witness_value:.6f}] ({alpha.status})")
    print(f"omega_implicit in [{omega.value:.6f}, {omega.witness_value:.6f}] ({omega.status})")
    V = report.bounds["value"]
    print(f"{V / alpha.value:.4f} >= J >= {V / (1 - omega.value):.4f}")

    if args.plot:
        from hcmpc.plots import closed_loop_figure, save_figure

        save_figure(closed_loop_figure(run, mpc.problem, mpc.solve(x0)), args.plot)
        print(f"figure written to {args.plot}")


if __name__ == "__main__":
    main()
