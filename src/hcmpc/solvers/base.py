"""Backend protocol (and the registry's names, from :mod:`hcmpc.backends`).

A backend turns an :class:`~hcmpc.problem.OptimalControlProblem` into a
:class:`BuiltSolver` once; the built solver is then called many times with
warm starts. Backends are registered by name with their declared
capabilities and imported lazily (:mod:`hcmpc.backends`), so that a
missing optional package only matters when that backend is asked for.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError, InfeasibleError, SolverError
from hcmpc.interrupts import raise_pending
from hcmpc.models.dynamics import LinearDynamics
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import NonFiniteValueError, Solution, Status
from hcmpc.solvers._output import solver_output_to_stderr
from hcmpc.solvers.options import (Option, check_options, trusting_solver_options,
                                  tunes_a_tolerance)
from hcmpc.backends import Capabilities, declared, default_backend, get_backend
from hcmpc.solvers.kkt_check import kkt_check
from hcmpc.solvers.soft import refuse_soft, soft_checked
from hcmpc.solvers.value_check import BARELY_FEASIBLE, checked_value
from hcmpc.solvers.verify import CheckTolerances, findings, trajectory_check
from hcmpc.transcription.condensed import CondensedQP, condense
from hcmpc.transcription.stage_lp import StageLP

__all__ = ["Backend", "BuiltSolver", "build_solver", "validate_solver"]


class BuiltSolver(ABC):
    """A solver for one problem, built once and solved many times.

    :meth:`solve` is the one entry point: it calls the backend's
    :meth:`_solve`, checks every solution the backend calls optimal
    (:mod:`hcmpc.solvers.verify`: dynamics residual, constraint violation and
    value of the returned trajectory, within :attr:`tolerances`) and confirms
    reported infeasibility of affine problems with an LP.
    """

    problem: OptimalControlProblem
    backend_name: str
    #: True for solvers that return an iterate rather than a converged optimum
    #: (real-time iteration); certificates refuse them. Set from the backend's
    #: :class:`Capabilities` (``converged``) for a registered ``backend_name``
    is_approximate: bool = False
    #: True for solvers that start from a warm start's trajectories (NLP backends);
    #: QP active-set solvers only read its active set. Set from the backend's
    #: :class:`Capabilities` (``initial_guess``) for a registered ``backend_name``
    uses_initial_guess: bool = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        caps = declared(cls.__dict__.get("backend_name", ""))
        if caps is not None:
            cls.is_approximate = not caps.converged
            cls.uses_initial_guess = caps.initial_guess
    #: relative tolerances of the solution check
    tolerances: CheckTolerances = CheckTolerances()
    #: check solutions with compiled stage functions (backends that compile anyway)
    compiled_check: bool = False
    #: whether an optimal solution of a linear-quadratic problem is also checked against the
    #: exact KKT point of its active set (:mod:`hcmpc.solvers.value_check`); every converged
    #: backend is (DAQP included: its own tolerances are options)
    checks_value: bool = True
    #: the independent solver of a value check (``value_check.reference_solver``): its
    #: solutions get the residual check only, never the value check that asked for them
    is_reference: bool = False
    #: the solver package may print from C (IPOPT, fatrop, OSQP): its solves run with file
    #: descriptor 1 on stderr (:mod:`hcmpc.solvers._output`), so stdout stays the caller's
    writes_output: bool = False
    #: a nonlinear solver with a stopping tolerance of the user's (set by :func:`build_solver`):
    #: its optimal solutions are also checked for first-order optimality by hcmpc
    #: (:mod:`hcmpc.solvers.kkt_check`), since its own stopping test is no longer hcmpc's
    checks_kkt: bool = False

    @abstractmethod
    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        """Backend-specific solve; must map every outcome to a :class:`Status`.

        A successful solution carries the solver's own predicted states and
        inputs and, as ``value``, the solver's own objective; :meth:`solve`
        recomputes the stage costs from the trajectory and compares.
        """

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

        Returns
        -------
        Solution
            ``OPTIMAL`` only when the returned trajectory passed the check;
            ``INACCURATE`` (with the numbers in ``message``) when it did not.
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.size != self.problem.nx:
            raise ConfigError("x0", f"expected {self.problem.nx} entries, got {x0.size}")
        if not all(map(math.isfinite, x0.tolist())):
            raise ConfigError("x0", f"entries must be finite, got {x0.tolist()}")
        try:
            if self.writes_output:
                with solver_output_to_stderr():
                    sol = self._solve(x0, warm_start)
            else:
                sol = self._solve(x0, warm_start)
        except NonFiniteValueError as err:
            sol = self.failed(x0, Status.NUMERICAL_ERROR, "non-finite", 0.0, 0, str(err))
        raise_pending()  # a signal a compiled solver swallowed still stops the run
        if sol.success:
            sol = self._checked(x0, sol)
        elif sol.status in _UNCONFIRMED:
            sol = self._confirmed(x0, sol)
        if check and not sol.success:
            if sol.status is Status.INFEASIBLE:
                raise InfeasibleError(self.problem.name, x0, sol.message)
            raise SolverError(
                f"{self.backend_name} failed on {self.problem.name} at x = {x0.tolist()}: "
                f"{sol.status.value} ({sol.raw_status}) {sol.message}".rstrip()
            )
        return sol

    def _checked(self, x0: np.ndarray, sol: Solution) -> Solution:
        """``sol`` with the stage costs of its trajectory, or ``INACCURATE`` with the numbers.

        A soft problem's solution is checked by :func:`~hcmpc.solvers.soft.soft_checked`
        (its slacks read off the trajectory, the exact penalty tested on ``soft_dual_max``).
        """
        if self.problem.is_soft:
            return soft_checked(self, x0, sol, sol.soft_dual_max)
        tol = self.tolerances
        try:
            report = trajectory_check(self.problem, self.compiled_check)(
                x0, sol.states, sol.inputs, min(tol.dynamics, tol.constraints))
        except ValueError as err:
            return self.failed(x0, Status.SOLVER_ERROR, sol.raw_status, sol.solve_time,
                               sol.iterations, f"{self.backend_name} returned {err}")
        problems = findings(report, sol.value, tol)
        by_value = self.problem.is_linear_quadratic and not self.is_approximate \
            and not self.is_reference
        if problems:
            inaccurate = Solution(
                status=Status.INACCURATE, value=sol.value, inputs=sol.inputs, states=sol.states,
                stage_costs=report.stage_costs, solve_time=sol.solve_time,
                iterations=sol.iterations, raw_status=sol.raw_status, problem=sol.problem,
                x0=x0, active_set=sol.active_set, multipliers=sol.multipliers,
                message=f"{self.backend_name} reported {sol.raw_status!r} but "
                        + "; ".join(problems),
            )
            barely = report.dynamics <= tol.dynamics and report.violation <= BARELY_FEASIBLE \
                and len(problems) == 1  # only the constraint finding: value right, maybe
            return checked_value(self, x0, inaccurate) if by_value and barely else inaccurate
        accepted = Solution(
            status=sol.status, value=report.total, inputs=sol.inputs,
            states=sol.states, stage_costs=report.stage_costs, solve_time=sol.solve_time,
            iterations=sol.iterations, raw_status=sol.raw_status, problem=sol.problem, x0=x0,
            active_set=sol.active_set, message=sol.message, multipliers=sol.multipliers,
        )
        if not self.problem.is_linear_quadratic and self.checks_kkt and not self.is_approximate:
            unmet = kkt_check(self.problem)(x0, accepted.states, accepted.inputs, accepted.value)
            if unmet:
                return replace(accepted, status=Status.INACCURATE, message=(
                    f"{self.backend_name} reported {sol.raw_status!r} with V = {sol.value!r} "
                    f"but the trajectory fails the first-order conditions: {unmet}"))
        return checked_value(self, x0, accepted) if by_value and self.checks_value \
            and self.value_unverified(accepted) else accepted

    def value_unverified(self, sol: Solution) -> bool:
        """Whether an accepted solution still needs the value check (a backend whose own
        result is already hcmpc's verified KKT point says no)."""
        return True

    def same_as_reference(self) -> bool:
        """Whether this solver computes what the value check's independent DAQP solve would
        (then that solve is not repeated)."""
        return False

    def backends_used(self) -> tuple[str, ...]:
        """The backends that have produced this solver's solutions (its own, and any it
        falls back to)."""
        return (self.backend_name,)

    def condensed(self) -> CondensedQP | None:
        """The well-conditioned condensed QP of an affine problem (``None`` otherwise).

        QP backends return the QP they solve (``self.qp``); others build one on
        first use (for example for the explicit solvers of exact certificates).
        """
        qp = getattr(self, "qp", None)
        if isinstance(qp, CondensedQP):
            return qp
        if not self.problem.is_linear_quadratic:
            return None
        if "_diagnosis_qp" not in self.__dict__:
            self.__dict__["_diagnosis_qp"] = condense(self.problem)
        return self.__dict__["_diagnosis_qp"]

    def _confirmed(self, x0: np.ndarray, sol: Solution) -> Solution:
        """Infeasibility confirmed (or refuted) by an LP for affine problems.

        A reported infeasibility the LP refutes becomes ``NUMERICAL_ERROR``; an
        iteration limit or numerical failure on a problem the LP finds
        infeasible becomes ``INFEASIBLE``, with the first infeasible stage.
        Nonlinear problems keep the backend's status (its message says that a
        local infeasibility is not a proof).
        """
        lp = self.__dict__.get("_stage_lp")
        if lp is None:
            qp = getattr(self, "qp", None)
            if isinstance(qp, CondensedQP) and qp.stage_lp is not None:
                lp = qp.stage_lp
            elif isinstance(self.problem.dynamics, LinearDynamics) \
                    and self.problem.schedule.is_affine:
                lp = StageLP(self.problem)  # sparse: no condensing needed
            else:
                return sol
            self.__dict__["_stage_lp"] = lp
        found = lp.first_infeasible_stage(x0)
        if found is None:
            if sol.status is not Status.INFEASIBLE:
                return sol
            return replace(sol, status=Status.NUMERICAL_ERROR, message=(
                f"{self.backend_name} reports infeasibility ({sol.raw_status}) but an LP finds "
                "the constraints feasible: a numerical failure"))
        stage, labels = found
        kept = "x_1" if stage == 1 else f"x_1..x_{stage}"
        detail = (f"no input sequence in U keeps {kept} feasible; first infeasible "
                  f"predicted state x_{stage} (constraint {', '.join(labels)})")
        if sol.status is not Status.INFEASIBLE:
            detail += f"; {self.backend_name} stopped with {sol.status.value} ({sol.raw_status})"
        return replace(sol, status=Status.INFEASIBLE, message=detail)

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
        """States and stage costs of ``inputs`` applied from ``x0`` (open-loop forward pass).

        A utility only: reported trajectories are the solver's own (an open-loop
        re-simulation amplifies round-off like ``rho(A)^N``); only the
        approximate ``rti`` backend reports a rollout, and says so.
        """
        dyn = self.problem.dynamics
        cost = self.problem.cost
        states = np.empty((inputs.shape[0] + 1, self.problem.nx))
        states[0] = x0
        stage = np.empty(inputs.shape[0])
        for n, u in enumerate(inputs):
            stage[n] = cost(states[n], u)
            states[n + 1] = dyn.step(states[n], u)
        return states, stage


#: failures whose infeasibility :meth:`BuiltSolver._confirmed` checks
_UNCONFIRMED = (Status.INFEASIBLE, Status.MAX_ITERATIONS, Status.TIME_LIMIT,
                Status.NUMERICAL_ERROR)


class Backend(ABC):
    """Factory of :class:`BuiltSolver` objects for one solver package.

    Attributes
    ----------
    name : str
    capabilities : Capabilities
        What it can do (converged, linear-only, compiles, install hint, extra),
        declared once where it is registered; :attr:`install_hint` and
        :attr:`approximate` read it.
    options : mapping of str to Option
        The options :meth:`build` accepts, with their kinds (checked by
        :meth:`checked_options`).
    passthrough : str or None
        Prefix of options passed to the solver package (``"ipopt"``).
    requires : tuple of str
        Python modules the backend imports (a missing one makes :func:`get_backend`
        raise :class:`~hcmpc.exceptions.BackendUnavailableError` with :attr:`install_hint`).
    status_map : mapping
        The solver's own status codes and what they mean (:class:`~hcmpc.solution.Status`);
        unknown codes are solver errors (:meth:`Status.from_code`).

    Together these are the backend's contract, declared once as data: every
    backend rejects an unknown or wrong-typed option the same way
    (:meth:`checked_options`, :meth:`validate`), which one meta-test checks for
    every registered backend (``tests/solvers/test_contracts.py``).
    """

    name: str
    options: Mapping[str, Option] = {}
    passthrough: str | None = None
    passthrough_options: Mapping[str, Option] = {}
    requires: tuple[str, ...] = ()
    status_map: Mapping[Any, Status] = {}

    @property
    def capabilities(self) -> Capabilities:
        """What this backend can do, as declared where it is registered."""
        return declared(self.name) or Capabilities()

    @property
    def install_hint(self) -> str:
        """How to install what the backend needs (from :attr:`capabilities`)."""
        return self.capabilities.install_hint

    @property
    def approximate(self) -> bool:
        """Whether its solvers return approximate iterates (not :attr:`Capabilities.converged`)."""
        return not self.capabilities.converged

    @abstractmethod
    def supports(self, problem: OptimalControlProblem) -> str:
        """Empty string if supported, else the reason it is not."""

    @abstractmethod
    def build(self, problem: OptimalControlProblem, **options) -> BuiltSolver:
        """Build a solver for ``problem``."""

    def checked_options(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """``options`` checked against :attr:`options` (unknown names, wrong types, options
        that are not data); ``init_options`` of a backend that builds another (``sqp``,
        ``rti``) are checked as that backend's own."""
        out = check_options(self.name, options, self.options, self.passthrough,
                            self.passthrough_options)
        if "init_options" in out:
            nested = out.get("init_backend", self.options["init_backend"].default)
            get_backend(nested).checked_options(out["init_options"])
        return out

    def validate(self, problem: OptimalControlProblem, options: Mapping[str, Any]) -> None:
        """Raise the :class:`ConfigError` that :meth:`build` would raise for ``problem`` and
        ``options``, without building (unsupported problem, unknown or wrong-typed option)."""
        reason = self.supports(problem)
        if reason:
            raise ConfigError("solver.backend",
                              f"backend {self.name!r} cannot solve {problem.name}: {reason}")
        refuse_soft(self.name, problem)
        self.checked_options(options)


def validate_solver(problem: OptimalControlProblem, backend: str | None = None, *,
                    allow_solver_options: Iterable[str] = (), **options: Any) -> None:
    """Check that :func:`build_solver` would accept these arguments, without building."""
    with trusting_solver_options(allow_solver_options), solver_output_to_stderr():
        get_backend(backend or default_backend(problem)).validate(problem, options)


def build_solver(problem: OptimalControlProblem, backend: str | None = None, *,
                 allow_solver_options: Iterable[str] = (), **options: Any) -> BuiltSolver:
    """Build a solver for ``problem`` with the named (or default) backend.

    ``options`` are the backend's options; those that are not data (they could
    load a library, name a file or redirect output) are refused unless named in
    ``allow_solver_options`` (or allowed by an enclosing
    :func:`~hcmpc.solvers.options.trusting_solver_options`).
    """
    name = backend or default_backend(problem)
    impl = get_backend(name)
    reason = impl.supports(problem)
    if reason:
        raise ConfigError("solver.backend", f"backend {name!r} cannot solve {problem.name}: {reason}")
    refuse_soft(name, problem)
    with trusting_solver_options(allow_solver_options), solver_output_to_stderr():
        solver = impl.build(problem, **options)
    solver.checks_kkt = solver.checks_kkt or tunes_a_tolerance(
        options, impl.options, impl.passthrough, impl.passthrough_options)
    return solver

