"""The HC-MPC controller and its cached auxiliary solvers.

:class:`HCMPC` builds the solver of eq:VN_Ntilde once and, on demand, the
solvers of every auxiliary problem the certificates read (``V_M`` of eq:VN
for any ``M``, ``V_Ntilde^Ntilde``, HC problems at other horizons), each built
once per horizon and reused.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.solution import Solution
from hcmpc.solvers.base import BuiltSolver, build_solver, validate_solver
from hcmpc.solvers.options import allowed_names
from hcmpc.backends import (AUX_NLP_BACKEND, capabilities, converged_nlp_backends,
                            default_backend)


def solver_key(backend: str, kind: str, *horizons: int) -> tuple:
    """The :class:`SolverCache` key of a solver: its backend, its kind and its horizons.

    ``kind`` is ``"hc"`` (eq:VN_Ntilde, horizons ``N, Ntilde``) or ``"uc"``
    (``V_M`` of eq:VN, horizon ``M``); the one place this layout is written.
    """
    return (backend, kind, *horizons)


class SolverCache:
    """Built solvers of one problem family, keyed by ``(backend, kind, horizons...)``.

    Controllers of the same family at other horizons
    (:meth:`HCMPC.with_horizons`) share one cache, so each auxiliary problem is
    built once across a sweep of ``(N, Ntilde)``.
    """

    def __init__(self) -> None:
        self._solvers: dict[tuple, BuiltSolver] = {}

    def get(self, key: tuple, make: Callable[[], BuiltSolver]) -> BuiltSolver:
        """The solver cached under ``key``, built by ``make()`` on a miss."""
        solver = self._solvers.get(key)
        if solver is None:
            solver = self._solvers[key] = make()
        return solver

    def peek(self, key: tuple) -> BuiltSolver | None:
        """The solver cached under ``key``, or None (nothing is built)."""
        return self._solvers.get(key)

    def __len__(self) -> int:
        return len(self._solvers)

    def solved_by(self) -> list[str]:
        """The backends of the solvers built so far, with those they fell back to (sorted)."""
        return sorted({name for solver in self._solvers.values()
                       for name in solver.backends_used()})

    def __contains__(self, key: tuple) -> bool:
        return key in self._solvers


class HCMPC:
    """HC-MPC controller ``mu_N^Ntilde(x) = u_h^*(0|x)`` (eq:closed-loop-control).

    Parameters
    ----------
    problem : HCMPCProblem
    backend : str, optional
        Registered backend name; default ``daqp`` for linear-quadratic
        problems, ``ipopt`` otherwise.
    options : dict, optional
        Backend options, passed to every solver this controller builds.
    aux_backend : str, optional
        Backend for the auxiliary problems. By default the fastest backend that
        meets the certificates' tolerance (:func:`auto_aux_backend`): for a
        nonlinear problem the compiled ``sqp`` (KKT tolerance 1e-10) where it
        is available, else ``backend``; ``options`` go only to solvers of a
        backend the caller chose.
    cache : SolverCache, optional
        Built solvers shared with other controllers of the same family (see
        :meth:`with_horizons`); a new cache by default.
    allow_solver_options : sequence of str
        Names of options in ``options`` that are not data (they could load a
        library, name a file or redirect output, e.g. ``"ipopt.linear_solver"``
        with ``"ma27"``) and are used anyway; by default such options are a
        :class:`~hcmpc.exceptions.ConfigError` (see
        :mod:`hcmpc.solvers.options`).

    Examples
    --------
    >>> mpc = HCMPC(problem)                  # doctest: +SKIP
    >>> sol = mpc.solve([5.0])                # V_N^Ntilde(x0) and its trajectory
    >>> mpc.uc(2).solve([1.0]).value          # V_2(1.0)
    """

    def __init__(self, problem: HCMPCProblem, backend: str | None = None,
                 options: dict[str, Any] | None = None, aux_backend: str | None = None, *,
                 cache: SolverCache | None = None,
                 allow_solver_options: Iterable[str] = ()) -> None:
        self.problem = problem
        self.options = dict(options or {})
        #: option names allowed beyond the data options (``allow_solver_options``)
        self.allow_solver_options = allowed_names(allow_solver_options)
        hc = problem.hc()
        self.backend = backend or default_backend(hc)
        #: whether the auxiliary backend was chosen automatically (:func:`auto_aux_backend`)
        self.aux_backend_auto = aux_backend is None
        self.aux_backend = aux_backend or auto_aux_backend(hc, self.backend)
        self.cache = SolverCache() if cache is None else cache
        self._hc = hc
        if solver_key(self.backend, "hc", problem.N, problem.Ntilde) not in self.cache:
            validate_solver(hc, self.backend, allow_solver_options=self.allow_solver_options,
                            **self.options)  # errors now, the build on use

    @property
    def solver(self) -> BuiltSolver:
        """The solver of eq:VN_Ntilde (built on first use, shared through :attr:`cache`)."""
        hc = self._hc
        return self._get(("hc", self.problem.N, self.problem.Ntilde), lambda: hc, self.backend)

    @property
    def N(self) -> int:
        return self.problem.N

    @property
    def Ntilde(self) -> int:
        return self.problem.Ntilde

    def _get(self, key: tuple, make: Callable[[], OptimalControlProblem], backend: str) -> BuiltSolver:
        """Cached solver for ``key``; the problem is only built (and validated) on a miss."""
        chosen = backend == self.backend or not self.aux_backend_auto
        options = self.options if chosen else {}
        return self.cache.get(solver_key(backend, *key), lambda: build_solver(
            make(), backend, allow_solver_options=self.allow_solver_options, **options))

    def solved_by(self) -> list[str]:
        """The backends whose solvers (built through :attr:`cache`) produced solutions."""
        return self.cache.solved_by()

    def solve(self, x: np.ndarray, warm_start: Solution | None = None, check: bool = True) -> Solution:
        """Solve eq:VN_Ntilde at ``x``."""
        return self.solver.solve(x, warm_start=warm_start, check=check)

    def control(self, x: np.ndarray) -> np.ndarray:
        """The feedback ``mu(x)`` (first optimal input)."""
        return self.solve(x).first_input

    def hc(self, N: int, Ntilde: int) -> BuiltSolver:
        """Cached solver of eq:VN_Ntilde with other horizons (same sets)."""
        if (N, Ntilde) == (self.N, self.Ntilde):
            return self.solver
        return self._get(("hc", N, Ntilde), lambda: self.problem.hc(N, Ntilde), self.aux_backend)

    def uc(self, M: int) -> BuiltSolver:
        """Cached solver of ``V_M`` (eq:VN)."""
        return self._get(("uc", M), lambda: self.problem.uc(M), self.aux_backend)

    def tail(self) -> BuiltSolver:
        """Cached solver of ``V_Ntilde^Ntilde``."""
        return self.hc(self.Ntilde, self.Ntilde)

    def value_uc(self, M: int, x: np.ndarray) -> float:
        """``V_M(x)``; ``V_0 = 0``."""
        if M == 0:
            return 0.0
        return self.uc(M).solve(x).value

    def with_horizons(self, N: int, Ntilde: int) -> HCMPC:
        """A controller for other horizons that shares this one's solver cache."""
        return HCMPC(self.problem.with_horizons(N, Ntilde), self.backend, self.options,
                     None if self.aux_backend_auto else self.aux_backend, cache=self.cache,
                     allow_solver_options=self.allow_solver_options)

    def certifying(self) -> HCMPC:
        """The controller certification runs: this one, or, when the auxiliary backend was
        chosen automatically and differs from ``backend``, the same problem solved by the
        auxiliary backend throughout (closed loop included; the same optimum to its
        tolerance, sharing this controller's solver cache)."""
        if not self.aux_backend_auto or self.aux_backend == self.backend:
            return self
        return HCMPC(self.problem, self.aux_backend, None, self.aux_backend, cache=self.cache)


def auto_aux_backend(problem: OptimalControlProblem, backend: str) -> str:
    """The fastest certificate-grade backend for the auxiliary problems of ``problem``'s family.

    ``sqp`` (compiled Gauss-Newton SQP, KKT tolerance 1e-10) for a nonlinear
    problem when a C compiler and CasADi's HPIPM are available and ``backend``
    is a converged NLP backend (:func:`~hcmpc.solvers.base.converged_nlp_backends`, from
    the backends' declared capabilities); ``backend`` otherwise (the QP backends of
    linear-quadratic problems are exact already, and an approximate backend
    such as ``rti`` is refused by certificates either way).
    """
    if problem.is_linear_quadratic or backend not in converged_nlp_backends():
        return backend
    if problem.is_soft and not capabilities(AUX_NLP_BACKEND).soft_sets:
        return backend  # soft sets (hcmpc.sets.soft): the backend that solves them
    from hcmpc.compilation import find_compiler
    from hcmpc.transcription.sqp_kernels import hpipm_paths

    return AUX_NLP_BACKEND if find_compiler() and hpipm_paths() is not None else backend


class MPC:
    """Receding-horizon controller of any :class:`OptimalControlProblem`.

    For K-segment schedules ("multiple constraint horizons") and other
    problems outside the HC family; the closed loop applies the first
    optimal input and checks the first segment's constraint.
    """

    def __init__(self, problem: OptimalControlProblem, backend: str | None = None,
                 options: dict[str, Any] | None = None, *,
                 allow_solver_options: Iterable[str] = ()) -> None:
        self.problem = problem
        self.backend = backend or default_backend(problem)
        self.solver = build_solver(problem, self.backend,
                                   allow_solver_options=allow_solver_options,
                                   **dict(options or {}))

    @property
    def N(self) -> int:
        return self.problem.N

    def solved_by(self) -> list[str]:
        """The backends that produced this controller's solutions (fallbacks included)."""
        return sorted(set(self.solver.backends_used()))

    def solve(self, x: np.ndarray, warm_start: Solution | None = None, check: bool = True) -> Solution:
        """Solve the problem at ``x``."""
        return self.solver.solve(x, warm_start=warm_start, check=check)

    def control(self, x: np.ndarray) -> np.ndarray:
        return self.solve(x).first_input
