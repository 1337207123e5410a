"""Backend protocol and registry.

A backend turns an :class:`~hcmpc.problem.OptimalControlProblem` into a
:class:`BuiltSolver` once; the built solver is then called many times with
warm starts. Backends are registered by name and imported lazily, so that a
missing optional package only matters when that backend is asked for.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hcmpc.exceptions import BackendUnavailableError, ConfigError, InfeasibleError, SolverError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import NonFiniteValueError, Solution, Status


class BuiltSolver(ABC):
    """A solver for one problem, built once and solved many times."""

    problem: OptimalControlProblem
    backend_name: str
    #: True for solvers that return an iterate rather than a converged optimum
    #: (real-time iteration); certificates refuse them
    is_approximate: bool = False
    #: True for solvers that start from a warm start's trajectories (NLP backends);
    #: QP active-set solvers only read its active set
    uses_initial_guess: bool = False

    @abstractmethod
    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        """Backend-specific solve; must map every outcome to a :class:`Status`."""

    def solve(
        self, x0: np.ndarray, warm_start: Solution | None = None, check: bool = True
    ) -> Solution:
        """Solve at ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        warm_start : Solution, optional
            A previous solution (e.g. shifted) to start from.
        check : bool
            Raise :class:`~hcmpc.exceptions.InfeasibleError` or
            :class:`~hcmpc.exceptions.SolverError` on failure (default);
            with ``check=False`` the failed :class:`Solution` is returned.
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.size != self.problem.nx:
            raise ConfigError("x0", f"expected {self.problem.nx} entries, got {x0.size}")
        if not np.all(np.isfinite(x0)):
            raise ConfigError("x0", f"entries must be finite, got {x0.tolist()}")
        try:
            sol = self._solve(x0, warm_start)
        except NonFiniteValueError as err:
            sol = self.failed(x0, Status.NUMERICAL_ERROR, "non-finite", 0.0, 0, str(err))
        if check and not sol.success:
            if sol.status is Status.INFEASIBLE:
                raise InfeasibleError(self.problem.name, x0, sol.message)
            raise SolverError(
                f"{self.backend_name} failed on {self.problem.name} at x = {x0.tolist()}: "
                f"{sol.status.value} ({sol.raw_status}) {sol.message}".rstrip()
            )
        return sol

    def failed(self, x0: np.ndarray, status: Status, raw: str, time: float, iters: int,
               message: str = "") -> Solution:
        """A failed :class:`Solution` (value NaN, empty trajectories)."""
        return Solution(
            status=status,
            value=float("nan"),
            inputs=np.zeros((0, self.problem.nu)),
            states=np.zeros((0, self.problem.nx)),
            stage_costs=np.zeros(0),
            solve_time=time,
            iterations=iters,
            raw_status=raw,
            problem=self.problem.name,
            x0=x0,
            message=message,
        )

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States and stage costs of ``inputs`` applied from ``x0`` (exact forward pass)."""
        dyn = self.problem.dynamics
        cost = self.problem.cost
        states = np.empty((inputs.shape[0] + 1, self.problem.nx))
        states[0] = x0
        stage = np.empty(inputs.shape[0])
        for n, u in enumerate(inputs):
            stage[n] = cost(states[n], u)
            states[n + 1] = dyn.step(states[n], u)
        return states, stage


class Backend(ABC):
    """Factory of :class:`BuiltSolver` objects for one solver package."""

    name: str
    #: ``pip install`` hint when the package is missing
    install_hint: str = ""

    @abstractmethod
    def supports(self, problem: OptimalControlProblem) -> str:
        """Empty string if supported, else the reason it is not."""

    @abstractmethod
    def build(self, problem: OptimalControlProblem, **options) -> BuiltSolver:
        """Build a solver for ``problem``."""


@dataclass(frozen=True)
class _Entry:
    module: str
    cls: str
    install_hint: str


_REGISTRY: dict[str, _Entry] = {
    "daqp": _Entry("hcmpc.solvers.daqp_", "DaqpBackend", "pip install daqp"),
    "osqp": _Entry("hcmpc.solvers.osqp_", "OsqpBackend", 'pip install "hcmpc[osqp]"'),
    "ipopt": _Entry("hcmpc.solvers.ipopt_", "IpoptBackend", "pip install casadi"),
    "fatrop": _Entry("hcmpc.solvers.fatrop_", "FatropBackend", "pip install casadi"),
    "ipopt-compiled": _Entry("hcmpc.solvers.fatrop_", "IpoptCompiledBackend", "pip install casadi"),
    "rti": _Entry("hcmpc.solvers.rti", "RTIBackend", "pip install casadi"),
    "daqp-fast": _Entry("hcmpc.solvers.daqp_fast", "DaqpFastBackend", "pip install daqp"),
}


def register_backend(name: str, module: str, cls: str, install_hint: str = "") -> None:
    """Register a backend class ``module:cls`` under ``name``."""
    _REGISTRY[name] = _Entry(module, cls, install_hint)


def backend_names() -> list[str]:
    """Names of all registered backends (installed or not)."""
    return sorted(_REGISTRY)


def get_backend(name: str) -> Backend:
    """Instantiate the backend registered as ``name``.

    Raises
    ------
    BackendUnavailableError
        Unknown name (the message lists the known ones) or missing package
        (the message says what to install).
    """
    if name not in _REGISTRY:
        raise BackendUnavailableError(
            f"unknown backend {name!r}; available: {', '.join(backend_names())}"
        )
    entry = _REGISTRY[name]
    try:
        module = importlib.import_module(entry.module)
    except ImportError as err:
        raise BackendUnavailableError(
            f"backend {name!r} needs a package that is not installed ({err}); "
            f"install it with: {entry.install_hint}"
        ) from err
    return getattr(module, entry.cls)()


def default_backend(problem: OptimalControlProblem) -> str:
    """``daqp`` for linear-quadratic problems, ``ipopt`` otherwise."""
    return "daqp" if problem.is_linear_quadratic else "ipopt"


def build_solver(problem: OptimalControlProblem, backend: str | None = None, **options) -> BuiltSolver:
    """Build a solver for ``problem`` with the named (or default) backend."""
    name = backend or default_backend(problem)
    impl = get_backend(name)
    reason = impl.supports(problem)
    if reason:
        raise ConfigError("solver.backend", f"backend {name!r} cannot solve {problem.name}: {reason}")
    return impl.build(problem, **options)
