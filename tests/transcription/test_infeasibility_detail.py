"""An infeasible solve names the set that binds, not "a dynamics violation" (issue 29)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hcmpc.config import load_config
from hcmpc.solvers.base import build_solver

ROOT = Path(__file__).resolve().parents[2]


def test_the_pendulum_at_a_corner_of_X1_names_X1_at_x1():
    """From x0 = (-0.6, -3) even the largest torque cannot keep the angle in X1 at x_1."""
    cfg = load_config(ROOT / "examples" / "pendulum" / "pendulum.toml")
    solver = build_solver(cfg.ocp, "ipopt")
    sol = solver.solve(np.array([-0.6, -3.0]), check=False)
    assert not sol.success
    assert "X1 at x_1 is likely what makes x0 infeasible" in sol.message, sol.message
    assert "outside X1 by " in sol.message and "u_0 = [15.0] at its bounds" in sol.message
    assert "largest violation" not in sol.message  # no longer "a dynamics violation at x_1"
    # the state named is the dynamics' own: one step of the model with the largest torque
    reached = cfg.ocp.dynamics.step(np.array([-0.6, -3.0]), np.array([15.0]))
    assert f"x_1 = {np.round(reached, 4).tolist()}" in sol.message
    assert reached[0] < -0.6  # the angle leaves X1 = [-0.6, 0.6] x [-3, 3]
