"""Inverted pendulum, the model module of pendulum.toml (loaded from this folder only).

State ``x = (theta, omega)``: angle from upright [rad] and angular velocity [rad/s]; input
``u``: torque [N m]. The upright equilibrium ``x = 0, u = 0`` is unstable.

``ode`` is called once by hcmpc with CasADi symbols (``casadi.SX``), so it uses ``casadi.sin``
(not ``numpy.sin``) and returns the derivative as one column (``casadi.vertcat``).
"""

import casadi as ca

G, LENGTH, MASS, DAMPING = 9.81, 1.0, 1.0, 0.1


def ode(x, u):
    """``dx/dt = f(x, u)`` of the pendulum."""
    theta, omega = x[0], x[1]
    domega = (G / LENGTH) * ca.sin(theta) - DAMPING * omega + u[0] / (MASS * LENGTH**2)
    return ca.vertcat(omega, domega)
