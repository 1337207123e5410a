"""The paper's scalar example (Section VI-A) in Python: x+ = 1.5 x + u.

Run:  python examples/scalar.py

Builds the HC-MPC problem of examples/scalar.toml, solves it at x0 = 5, runs the closed loop and
computes the exact a priori certificates (one-dimensional: the critical-region partition).
"""

from hcmpc import HCMPC, Box, HCMPCProblem, LinearDynamics, QuadraticCost, simulate
from hcmpc.certificates import certify

problem = HCMPCProblem(
    dynamics=LinearDynamics(A=1.5, B=1.0),          # numbers are 1x1 matrices
    cost=QuadraticCost(Q=1.0, R=16.0),
    inputs=Box([-5.0], [5.0]),
    X1=Box([-5.0], [5.0]), X2=Box([-15.0], [15.0]),
    N=5, Ntilde=3,
)
mpc = HCMPC(problem)
run = simulate(mpc, [5.0], steps=200)
report = certify(mpc, x0=[5.0])
alpha, omega = report["alpha_implicit"], report["omega_implicit"]
V, J = report.bounds["value"], run.closed_loop_cost
print(f"V = {V:.6f}, J = {J:.6f}")
print(f"alpha_implicit = {alpha.value:.6f} ({alpha.status}), "
      f"omega_implicit = {omega.value:.6f} ({omega.status})")
print(f"V/alpha = {V / alpha.value:.4f} >= J = {J:.4f} >= V/(1-omega) = {V / (1 - omega.value):.4f}")
assert V / alpha.value >= J >= V / (1 - omega.value)
