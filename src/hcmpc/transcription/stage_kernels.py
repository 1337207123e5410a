"""The per-stage SX kernels of :class:`~hcmpc.transcription.structured.StructuredOCP`.

One :class:`DynamicsFunctions` (dynamics and stage cost, shared by every stage ``k < N``) and
one :class:`StageFunctions` per kind of stage (its path rows ``c_k``): values, Jacobians and
the Hessians of the stage Lagrangian, written in SX once per kind and mapped over each run of
identical stages by the assembly.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from hcmpc.sets.polyhedral import Polytope
from hcmpc.transcription.layout import Stage


@dataclass(eq=False)
class StageFunctions:
    """Per-stage SX kernels of the path rows ``c_k`` of one kind of stage."""

    rows: int
    labels: list[tuple[int, str]]  # (0: own row on x_k / 1: linked row on x_{k+1}, label)
    val: ca.Function  # (x, u) -> c                 terminal: (x) -> c
    jac: ca.Function  # (x, u) -> dc/d(x, u)         terminal: (x) -> dc/dx
    hess: ca.Function  # (x, u, mu) -> Hess(mu' c)   terminal: (x, mu) -> Hess(mu' c)


@dataclass(eq=False)
class DynamicsFunctions:
    """SX kernels of the dynamics and stage cost, shared by every stage ``k < N``."""

    val: ca.Function  # (x, u) -> (f, l)
    jac: ca.Function  # (x, u) -> (df/d(x,u), grad l)
    hess: ca.Function  # (x, u, s, lam) -> Hess(s l - lam' f)
    gn: ca.Function  # (x, u) -> Hess(l)  (Gauss-Newton Hessian of the RTI QP)


def dynamics_functions(f: ca.Function, l: ca.Function, nx: int, nu: int) -> DynamicsFunctions:
    """The dynamics and stage-cost kernels of ``f(x, u)`` and ``l(x, u)``."""
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    xu = ca.vertcat(x, u)
    F = f(x, u)
    cost = l(x, u)
    s = ca.SX.sym("s")
    lam = ca.SX.sym("lam", nx)
    H = ca.hessian(s * cost - ca.dot(lam, F), xu)[0]
    return DynamicsFunctions(
        val=ca.Function("hc_dyn_val", [x, u], [F, cost]),
        jac=ca.Function("hc_dyn_jac", [x, u], [ca.jacobian(F, xu), ca.gradient(cost, xu)]),
        hess=ca.Function("hc_dyn_hess", [x, u, s, lam], [H]),
        gn=ca.Function("hc_dyn_gn", [x, u], [ca.hessian(cost, xu)[0]]),
    )


def stage_functions(stage: Stage, terminal: bool, f: ca.Function, nx: int, nu: int,
                    inputs: object) -> StageFunctions:
    """The path-row kernels of ``stage`` (``terminal``: on ``x_N`` alone).

    A polytopic input set ``inputs`` adds its rows ``H u - h`` ahead of the stage's own.
    """
    x = ca.SX.sym("x", nx)
    rows: list[ca.SX] = []
    labels: list[tuple[int, str]] = []
    for part in stage.own:
        expr = ca.SX(part.expressions(x, x))  # type: ignore[arg-type]
        rows.append(expr)
        labels += [(0, stage.own_label)] * expr.shape[0]
    tag = f"hc_path{stage.k}"
    if terminal:
        c = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        mu = ca.SX.sym("mu", c.shape[0])
        H = ca.hessian(ca.dot(mu, c), x)[0] if c.shape[0] else ca.SX(nx, nx)
        return StageFunctions(
            c.shape[0], labels, ca.Function(f"{tag}_val", [x], [c]),
            ca.Function(f"{tag}_jac", [x], [ca.jacobian(c, x)]),
            ca.Function(f"{tag}_hess", [x, mu], [H]),
        )
    u = ca.SX.sym("u", nu)
    xu = ca.vertcat(x, u)
    if isinstance(inputs, Polytope):
        rows.insert(0, ca.mtimes(ca.DM(inputs.H), u) - ca.DM(inputs.h))
        labels = [(0, "U")] * inputs.H.shape[0] + labels
    if stage.linked:
        F = f(x, u)
        for part in stage.linked:
            expr = ca.SX(part.expressions(x, F))  # type: ignore[arg-type]
            rows.append(expr)
            labels += [(1, stage.linked_label)] * expr.shape[0]
    c = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    mu = ca.SX.sym("mu", c.shape[0])
    H = ca.hessian(ca.dot(mu, c), xu)[0] if c.shape[0] else ca.SX(nx + nu, nx + nu)
    return StageFunctions(
        c.shape[0], labels, ca.Function(f"{tag}_val", [x, u], [c]),
        ca.Function(f"{tag}_jac", [x, u], [ca.jacobian(c, xu)]),
        ca.Function(f"{tag}_hess", [x, u, mu], [H]),
    )
