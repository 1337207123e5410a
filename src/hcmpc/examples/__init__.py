"""The paper's examples as importable problem factories.

Each module exposes ``problem(N, Ntilde)`` returning an
:class:`~hcmpc.problem.HCMPCProblem`, and ``X0``, the paper's initial state.
"""

from hcmpc.examples import double_integrator, quadrotor, scalar

EXAMPLES = {
    "scalar": scalar,
    "double-integrator": double_integrator,
    "quadrotor": quadrotor,
}

__all__ = ["EXAMPLES", "double_integrator", "quadrotor", "scalar"]
