"""Values checked by what they mean: a linear-quadratic solution against its exact KKT point.

The residual check of :mod:`hcmpc.solvers.verify` bounds the dynamics residual
and the constraint violation of a returned trajectory, not the error of its
value: on an unstable, saturated system a trajectory whose residuals are
``1e-8`` (relative) may drift off the edge of ``X1`` and carry a value wrong
in the sixth digit. For a linear-quadratic problem the value *of* a guessed
active set is computable exactly: the condensed QP
(:func:`~hcmpc.transcription.condensed.condense`) is the model re-simulated
from its inputs (``u_j = K x_j + v_j``, well conditioned), and the KKT point
of an active set (:class:`~hcmpc.solvers.recall.ActiveSetRecall`) is verified
primal and dual feasible, i.e. it is the optimum of eq:VN_Ntilde (or eq:VN).

:func:`checked_value` therefore reads the active set off a backend's solution
(rows whose slack is within a few relative tolerances of zero), recalls its
KKT point and

* accepts the solution unchanged when its value matches the exact one to the
  solver's value tolerance;
* otherwise *polishes* it: the solution becomes that KKT point (states,
  inputs and value of the re-simulated trajectory), and the message says by
  how much the backend's value was off;
* reports it ``INACCURATE`` (with the numbers) when no guessed active set
  verifies and an independent DAQP solve of the same QP disagrees or fails.

A barely feasible solution (only its constraint violation, at most
:data:`BARELY_FEASIBLE`, failed the residual check) is accepted when its value
is right to tolerance: the solution becomes the verified point of its active
set, feasible to round-off.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hcmpc.solution import Solution, Status
from hcmpc.solvers.recall import ActiveSetRecall, Recalled
from hcmpc.solvers.verify import findings, trajectory_check
from hcmpc.transcription.condensed import CondensedQP, condense

if TYPE_CHECKING:
    from hcmpc.solvers.base import BuiltSolver

#: largest relative constraint violation of a solution still called barely feasible
BARELY_FEASIBLE = 1e-6
#: relative slack below which a row is guessed active (tried in order)
ACTIVE_THRESHOLDS = (1e-9, 1e-7, 1e-5)


def _condensed(solver: BuiltSolver) -> CondensedQP:
    """The well-conditioned condensing of ``solver``'s problem (pre-stabilised where plain
    condensing is ill-conditioned), whatever condensing the backend itself was asked for."""
    if "_value_qp" not in solver.__dict__:
        solver.__dict__["_value_qp"] = solver.__dict__.get("_diagnosis_qp") or condense(
            solver.problem)
    return solver.__dict__["_value_qp"]


def _recall(solver: BuiltSolver) -> ActiveSetRecall | None:
    """The recall data of :func:`_condensed` (built once; ``None`` when too large)."""
    if "_value_recall" not in solver.__dict__:
        qp = _condensed(solver)
        usable = ActiveSetRecall.affordable(qp)
        solver.__dict__["_value_recall"] = ActiveSetRecall(qp) if usable else None
    return solver.__dict__["_value_recall"]


def _slacks(solver: BuiltSolver, recall: ActiveSetRecall, x0: np.ndarray,
            sol: Solution) -> tuple[np.ndarray, float]:
    """Slacks ``b + S x0 - A v`` of the solution's ``v`` (all rows of the recall), and a scale."""
    qp = _condensed(solver)
    U = np.asarray(sol.inputs, dtype=float)
    if qp.gain is not None:
        U = U - np.asarray(sol.states[:-1], dtype=float) @ qp.gain.T
    v = U.reshape(-1)
    Av = np.concatenate([v[recall.ub_idx], -v[recall.lb_idx], qp.G @ v])
    Sb = np.concatenate([np.zeros(recall.ub_idx.size + recall.lb_idx.size), qp.S @ x0])
    rhs = recall.b0 + Sb
    scale = 1.0 + float(np.abs(rhs).max(initial=0.0)) + float(np.abs(Av).max(initial=0.0))
    return rhs - Av, scale


def _exact(solver: BuiltSolver, x0: np.ndarray, sol: Solution) -> Recalled | None:
    """The verified KKT point of the solution's active set (guessed at a few thresholds)."""
    recall = _recall(solver)
    if recall is None or sol.inputs.shape[0] != solver.problem.N:
        return None
    tried: set[bytes] = set()
    own = sol.active_set
    if own is not None and own.shape == (recall.m,) and own.dtype == bool \
            and solver.__dict__.get("_value_qp") is getattr(solver, "qp", None):
        found = recall.solve(x0, own)  # the backend's own active set (DAQP's working set)
        if found is not None:
            return found
        tried.add(own.tobytes())
    slack, scale = _slacks(solver, recall, x0, sol)
    for threshold in ACTIVE_THRESHOLDS:
        active = slack <= threshold * scale
        key = active.tobytes()
        if key in tried:
            continue
        tried.add(key)
        found = recall.solve(x0, active)
        if found is not None:
            return found
    return None


def reference_solver(solver: BuiltSolver) -> BuiltSolver:
    """The independent DAQP solver of ``solver``'s problem (built once, default options).

    It is a *reference*: its own solutions get the residual check but never this
    module's value check (:attr:`~hcmpc.solvers.base.BuiltSolver.is_reference`),
    so checking a value never re-enters itself (a barely infeasible point once
    built a new reference solver per level until a RecursionError).
    """
    if "_value_daqp" not in solver.__dict__:
        from hcmpc.solvers.base import build_solver

        ref = build_solver(solver.problem, "daqp")
        ref.is_reference = True
        solver.__dict__["_value_daqp"] = ref
    return solver.__dict__["_value_daqp"]


def _independent(solver: BuiltSolver, x0: np.ndarray, sol: Solution) -> Solution | None:
    """An independent DAQP solve of the same problem, or ``None`` if it fails."""
    if solver.is_reference:  # pragma: no cover - _checked never calls in for a reference
        return None
    if solver.same_as_reference():
        return sol if sol.status is Status.OPTIMAL else None  # the reference would repeat it
    ref = reference_solver(solver).solve(x0, check=False)
    return ref if ref.status is Status.OPTIMAL else None


def _as_solution(solver: BuiltSolver, x0: np.ndarray, sol: Solution, states: np.ndarray,
                 inputs: np.ndarray) -> Solution | None:
    """``sol`` with the trajectory ``(states, inputs)`` and its checked stage costs."""
    states = np.ascontiguousarray(states, dtype=float)
    inputs = np.ascontiguousarray(inputs, dtype=float)
    report = trajectory_check(solver.problem)(x0, states, inputs)
    if findings(report, report.total, solver.tolerances):
        return None
    return replace(sol, status=Status.OPTIMAL, value=report.total, states=states,
                   inputs=inputs, stage_costs=report.stage_costs, multipliers=None)


def checked_value(solver: BuiltSolver, x0: np.ndarray, sol: Solution) -> Solution:
    """``sol`` accepted, polished or marked inaccurate by its exact value (module docstring).

    Parameters
    ----------
    solver : BuiltSolver
        The solver of a linear-quadratic problem that returned ``sol``.
    x0 : ndarray
    sol : Solution
        ``OPTIMAL`` (checked) or ``INACCURATE`` (failed the residual check).
    """
    found = _exact(solver, x0, sol)
    how = "the exact KKT point of its active set"
    exact: Solution | None = None
    if found is not None:
        gap = abs(sol.value - found.value) / max(1.0, abs(found.value))
        if sol.status is Status.OPTIMAL and gap <= solver.tolerances.value:
            return sol  # the common case: right to tolerance, nothing more to build
        exact = _as_solution(solver, x0, sol, found.states, found.inputs)
    if exact is None:
        exact = _independent(solver, x0, sol)
        how = "an independent DAQP solve"
    name = solver.backend_name
    if exact is None:
        if sol.status is Status.INACCURATE:
            return sol
        return replace(sol, status=Status.INACCURATE, message=(
            f"{name} reported {sol.raw_status!r} with V = {sol.value!r}, but neither the KKT "
            "point of its active set nor an independent DAQP solve confirms the value"))
    gap = abs(sol.value - exact.value) / max(1.0, abs(exact.value))
    if sol.status is Status.OPTIMAL and gap <= solver.tolerances.value:
        return sol
    if sol.status is Status.INACCURATE and gap > solver.tolerances.value:
        return sol  # a wrong value of an infeasible trajectory stays inaccurate
    note = (f"polished: {name} returned V = {sol.value!r} ({sol.status.value}), {how} gives "
            f"{exact.value!r} (relative {gap:.3g}); the solution is that point")
    if sol.status is Status.INACCURATE and gap <= solver.tolerances.value:
        note = (f"accepted: {name}'s value {sol.value!r} is right to {gap:.3g} ({how}); "
                f"trajectory replaced by that point, feasible to round-off ({sol.message})")
    return replace(exact, raw_status=sol.raw_status, solve_time=sol.solve_time,
                   iterations=sol.iterations, message=note)
