"""Verification of an exported controller: the same closed loop in C and in Python.

From each initial state the Python controller runs its closed loop
(:func:`hcmpc.simulate`, eq:closed-loop-dynamics) and the compiled
``hcmpc_step`` runs its own on the same plant (the model). At every step the
inputs must agree to :data:`INPUT_TOL` (absolute, scaled: divided by
``max(1, |u_python|_inf)``), the values ``V(x_k)`` to the same relative
tolerance, and the statuses must be equal, including where the Python loop
stops: a state the Python controller refuses (infeasible) must be refused by C
with the same status. States are drawn from ``X1`` (:func:`sample_states`), and
one infeasible state (:func:`refused_state`) checks the refusal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC, MPC
from hcmpc.export.build import CompiledController
from hcmpc.solution import Status

#: largest accepted input difference (absolute, scaled by max(1, |u|_inf)) and relative
#: difference of values between the exported and the Python controller
INPUT_TOL = 1e-8
#: the closed loop's status when every step succeeded (:class:`~hcmpc.closed_loop.ClosedLoopResult`)
COMPLETED = "completed"


@dataclass(frozen=True)
class TrajectoryCheck:
    """One closed loop run in Python and in C.

    Attributes
    ----------
    x0 : tuple of float
    steps : int
        Steps compared (the Python loop's length).
    python_status, c_status : str
        ``"completed"`` or the status of the step that failed.
    input_error : float
        Largest scaled input difference over the steps.
    value_error : float
        Largest relative difference of ``V(x_k)``.
    iterations : int
        Most solver iterations of a C step.
    iteration_mismatches : int or None
        Steps whose C iterations differ from the Python controller's (the
        nonlinear export runs the same SQP; ``None``: not compared, the linear
        export's solver is not the Python backend's).
    """

    x0: tuple[float, ...]
    steps: int
    python_status: str
    c_status: str
    input_error: float
    value_error: float
    iterations: int
    iteration_mismatches: int | None = None
    #: the Python controller's states, first inputs (NaN where it refused) and statuses,
    #: step for step: the reference the export's self-check (``hcmpc_check.c``) replays
    reference_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False,
                                         compare=False)
    reference_inputs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False,
                                         compare=False)
    reference_statuses: tuple[str, ...] = field(default=(), repr=False, compare=False)

    @property
    def passed(self) -> bool:
        return (self.python_status == self.c_status and self.input_error <= INPUT_TOL
                and self.value_error <= INPUT_TOL)


@dataclass(frozen=True)
class Verification:
    """Every :class:`TrajectoryCheck` of one export."""

    checks: tuple[TrajectoryCheck, ...]
    backend: str

    @property
    def passed(self) -> bool:
        """Every check passed, and at least one of them is a closed loop that completed."""
        completed = any(c.python_status == COMPLETED and c.steps for c in self.checks)
        return completed and all(c.passed for c in self.checks)

    @property
    def input_error(self) -> float:
        return max((c.input_error for c in self.checks), default=0.0)

    def to_dict(self) -> dict:
        """JSON-ready summary (for the README and the CLI's ``--json``)."""
        return {"passed": self.passed, "backend": self.backend, "tolerance": INPUT_TOL,
                "input_error": self.input_error,
                "checks": [{"x0": list(c.x0), "steps": c.steps, "python_status": c.python_status,
                            "c_status": c.c_status, "input_error": c.input_error,
                            "value_error": c.value_error, "iterations": c.iterations,
                            "iteration_mismatches": c.iteration_mismatches,
                            "passed": c.passed} for c in self.checks]}


def _name(status: Status | str) -> str:
    return status.value if isinstance(status, Status) else status


def check_trajectory(controller: HCMPC | MPC, compiled: CompiledController, x0: np.ndarray,
                     steps: int) -> TrajectoryCheck:
    """Run the closed loop from ``x0`` in Python and in C and compare (module docstring).

    A compiled controller with a warm start (:class:`~hcmpc.export.build.SQPController`)
    is reset first and its iterations are compared step for step.
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    reset = getattr(compiled, "reset", None)
    if reset is not None:
        reset()
    first = controller.solve(x0, check=False)
    if not first.success:  # a refused state: compare the verdicts, no closed loop to run
        res = compiled.step(x0)
        return TrajectoryCheck(x0=tuple(map(float, x0)), steps=0,
                               python_status=first.status.value, c_status=_name(res.status),
                               input_error=0.0, value_error=0.0, iterations=res.iterations,
                               reference_states=x0[None, :],
                               reference_inputs=np.full((1, compiled.nu), np.nan),
                               reference_statuses=(first.status.value,))
    run = simulate(controller, x0, steps)
    plant = controller.problem.dynamics
    K = run.inputs.shape[0]
    x, c_status, u_err, v_err, iters = x0.copy(), COMPLETED, 0.0, 0.0, 0
    mismatches = None if reset is None else 0
    for k in range(K + (run.status != COMPLETED)):
        res = compiled.step(x)
        iters = max(iters, res.iterations)
        if not res.success:
            c_status = _name(res.status)
            break
        if k == K:  # Python failed here and C did not
            c_status = COMPLETED
            break
        u_py = run.inputs[k]
        u_err = max(u_err, float(np.max(np.abs(res.u - u_py)) / max(1.0, np.max(np.abs(u_py)))))
        v_py = float(run.values[k])
        v_err = max(v_err, abs(res.value - v_py) / max(1.0, abs(v_py)))
        if mismatches is not None:
            mismatches += int(res.iterations != int(run.iterations[k]))
        x = plant.step(x, res.u)
    failed = run.status != COMPLETED
    inputs = run.inputs if not failed else np.vstack([run.inputs, np.full((1, compiled.nu),
                                                                          np.nan)])
    return TrajectoryCheck(x0=tuple(map(float, x0)), steps=K, python_status=run.status,
                           c_status=c_status, input_error=u_err, value_error=v_err,
                           iterations=iters, iteration_mismatches=mismatches,
                           reference_states=run.states[: K + failed],
                           reference_inputs=inputs,
                           reference_statuses=(Status.OPTIMAL.value,) * K
                           + ((run.status,) if failed else ()))


def _near_term_set(controller: HCMPC | MPC):
    if isinstance(controller, HCMPC):
        return controller.problem.X1
    return controller.problem.schedule.segments[0].constraint


def sample_states(controller: HCMPC | MPC, count: int, reference: np.ndarray | None = None,
                  seed: int = 0, tries: int = 400) -> list[np.ndarray]:
    """Up to ``count`` states in ``X1`` at which the Python controller is feasible.

    ``reference`` (e.g. the config's ``x0``) comes first when it qualifies; the
    others are uniform in the cube ``[-s, s]^nx`` with ``s = max |reference|``
    (1 without one), drawn with ``seed``.
    """
    X1 = _near_term_set(controller)
    nx = controller.problem.nx
    rng = np.random.default_rng(seed)
    scale = float(np.max(np.abs(reference))) if reference is not None else 1.0
    scale = scale if scale > 0 else 1.0
    candidates = [] if reference is None else [np.asarray(reference, dtype=float)]
    candidates += [rng.uniform(-scale, scale, nx) for _ in range(tries)]
    found: list[np.ndarray] = []
    for x in candidates:
        if len(found) == count:
            break
        if (X1 is None or X1.contains(x)) and controller.solve(x, check=False).success:
            found.append(x)
    return found


def refused_state(controller: HCMPC | MPC, reference: np.ndarray,
                  any_failure: bool = False) -> np.ndarray | None:
    """``2^k reference`` for the first ``k = 1..12`` at which the Python controller reports
    infeasibility, or with ``any_failure`` any status but optimal (the SQP proves no
    infeasibility); ``None`` if it never does."""
    for k in range(1, 13):
        x = np.asarray(reference, dtype=float) * 2.0**k
        status = controller.solve(x, check=False).status
        if status is Status.INFEASIBLE or (any_failure and status is not Status.OPTIMAL):
            return x
    return None


def verify(controller: HCMPC | MPC, compiled: CompiledController, states: list[np.ndarray],
           steps: int, progress: Callable[[int, int], None] | None = None) -> Verification:
    """:func:`check_trajectory` from each of ``states``; ``progress(i, n)`` before the i-th."""
    checks = []
    for i, x in enumerate(states):
        if progress is not None:
            progress(i, len(states))
        checks.append(check_trajectory(controller, compiled, x, steps))
    return Verification(checks=tuple(checks), backend=controller.backend)
