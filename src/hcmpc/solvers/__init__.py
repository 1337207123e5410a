"""Solver backends behind one protocol, registered by name with their capabilities."""

from hcmpc.solvers.base import Backend, BuiltSolver, build_solver
from hcmpc.backends import (
    Capabilities,
    backend_names,
    backends_with,
    capabilities,
    default_backend,
    get_backend,
    register_backend,
)

__all__ = [
    "Backend",
    "BuiltSolver",
    "Capabilities",
    "backend_names",
    "backends_with",
    "build_solver",
    "capabilities",
    "default_backend",
    "get_backend",
    "register_backend",
]
