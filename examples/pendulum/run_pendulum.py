"""The inverted pendulum of pendulum.toml, in Python: simulate and certify along the closed loop.

Run from anywhere:  python examples/pendulum/run_pendulum.py [--steps 120] [--plot pendulum.png]

The same problem twice: read from the TOML file (whose model module pendulum_model.py sits
beside it), and built directly in Python from the same right-hand side; both give the same
controller. Nonlinear models are certified a posteriori (Section VI-B): along the closed loop
from x0, not uniformly over X1.
"""

import argparse
from pathlib import Path

import numpy as np

from hcmpc import HCMPC, Box, ContinuousDynamics, HCMPCProblem, QuadraticCost, simulate
from hcmpc.certificates import CertifyOptions, certify
from hcmpc.config import load_config
from pendulum_model import ode  # the module beside this script (and beside pendulum.toml)

HERE = Path(__file__).resolve().parent


def python_problem() -> HCMPCProblem:
    """pendulum.toml written in Python."""
    return HCMPCProblem(
        dynamics=ContinuousDynamics(ode, nx=2, nu=1, dt=0.05, substeps=2),
        cost=QuadraticCost(Q=[10.0, 1.0], R=0.5),
        inputs=Box([-15.0], [15.0]),
        X1=Box([-0.6, -3.0], [0.6, 3.0]),
        X2=Box([-1.2, -6.0], [1.2, 6.0]),
        N=15, Ntilde=5,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=120, help="closed-loop steps (default 120)")
    parser.add_argument("--plot", default=None, help="write a figure of the closed loop here")
    args = parser.parse_args()

    cfg = load_config(HERE / "pendulum.toml")   # the module file beside the config may run
    x0 = cfg.simulation.x0
    mpc = HCMPC(python_problem())              # IPOPT (the model is nonlinear)
    assert np.isclose(mpc.solve(x0).value, cfg.run.controller().solve(x0).value, rtol=1e-6)

    run = simulate(mpc, x0, args.steps)
    print(f"V(x0) = {run.value_initial:.6f}, J = {run.closed_loop_cost:.6f} over "
          f"{run.times[-1]:.2f} s ({run.steps} steps of {run.dt} s)")

    report = certify(mpc, CertifyOptions(mode="a-posteriori", steps=args.steps), x0=x0)
    for name in ("alpha_rdp", "omega_rdp", "omega_implicit"):
        cert = report[name]
        print(f"{name:15s} {cert.value:.6f}  {cert.status}")
    b = report.bounds
    print(f"{b['upper']:.4f} >= J = {b['closed_loop_cost']:.4f} >= {b['lower']:.4f}")

    if args.plot:
        from hcmpc.plots import closed_loop_figure, save_figure

        save_figure(closed_loop_figure(run, mpc.problem, mpc.solve(x0)), args.plot)
        print(f"figure written to {args.plot}")


if __name__ == "__main__":
    main()
