"""Solver backends behind one protocol, registered by name."""

from hcmpc.solvers.base import (
    Backend,
    BuiltSolver,
    backend_names,
    build_solver,
    default_backend,
    get_backend,
    register_backend,
)

__all__ = [
    "Backend",
    "BuiltSolver",
    "backend_names",
    "build_solver",
    "default_backend",
    "get_backend",
    "register_backend",
]
