"""The RTI QP data and the compiled forward pass of :class:`~hcmpc.transcription.structured.StructuredOCP`."""

from __future__ import annotations

import casadi as ca
import numpy as np

from hcmpc.transcription.structured import QP_INF, StructuredOCP


def qp_function(ocp: StructuredOCP) -> ca.Function:
    """Gauss-Newton QP data at a linearisation point, in HPIPM's layout.

    ``qpdata(z, x0) -> (h, g, a, lba, uba, lbx, ubx)`` for the QP in ``dz``

    .. math::

        \\min_{dz}\\ \\tfrac12 dz^\\top H dz + \\nabla l(z)^\\top dz \\quad
        \\text{s.t.}\\ A_k dx_k + B_k du_k - dx_{k+1} = x_{k+1} - f(x_k, u_k),\\;
        c_k + C_k [dx_k; du_k] \\le 0,\\; lbw - z \\le dz \\le ubw - z,\\;
        dx_0 = x_0 - z_{x_0},

    with ``H`` the stage-cost Hessian (exact for a quadratic cost) and rows
    ordered ``[gap_0, c_0, gap_1, c_1, .., c_N]`` as HPIPM requires.
    """
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    nxu = nx + nu
    z = ca.MX.sym("z", ocp.nw)
    x0 = ca.MX.sym("x0", nx)
    Xs, _Us, XN = ocp.split(z)
    Xall = ca.horzcat(Xs, XN)
    val = ocp.stage_values(z, derivatives=True)
    A_parts, b_parts, lb_parts = [], [], []
    eye = ca.MX(ca.DM.eye(nx))
    for k in range(N + 1):
        if k < N:
            A_parts.append(ocp.row_block(ca.horzcat(val["JF"][k], -eye), k * nxu, nxu + nx))
            gap = Xall[:, k + 1] - val["F"][k]
            b_parts.append(gap)
            lb_parts.append(gap)
        r = ocp.path_rows[k]
        if r:
            width = nxu if k < N else nx
            A_parts.append(ocp.row_block(val["Jc"][k], k * nxu, width))
            b_parts.append(-val["c"][k])
            lb_parts.append(ca.MX(ca.DM.ones(r) * -QP_INF))
    H = ca.diagcat(*ocp.hessian_blocks(z, None, None, None))
    grad = ca.vertcat(*[val["gl"][k] for k in range(N)], ca.MX(nx, 1))
    lbw = np.where(np.isfinite(ocp.lbw), ocp.lbw, -QP_INF)
    ubw = np.where(np.isfinite(ocp.ubw), ocp.ubw, QP_INF)
    lbx = ca.vertcat(x0 - z[:nx], lbw[nx:] - z[nx:])
    ubx = ca.vertcat(x0 - z[:nx], ubw[nx:] - z[nx:])
    A = ca.vertcat(*A_parts)
    uba = ca.vertcat(*b_parts)
    lba = ca.vertcat(*lb_parts)
    dense = [ca.densify(v) for v in (grad, lba, uba, lbx, ubx)]
    return ca.Function("hc_qpdata", [z, x0], [H, dense[0], A, *dense[1:]],
                       ["z", "x0"], ["h", "g", "a", "lba", "uba", "lbx", "ubx"])


def rollout_function(ocp: StructuredOCP) -> ca.Function:
    """``rollout(x0, U) -> (X, l)``: states ``(nx, N+1)`` and stage costs ``(1, N)``."""
    f = ocp.problem.dynamics.casadi_function()
    l = ocp.problem.cost.casadi_function()
    x = ca.SX.sym("x", ocp.nx)
    u = ca.SX.sym("u", ocp.nu)
    step = ca.Function("hc_step", [x, u], [f(x, u), l(x, u)])
    x0 = ca.MX.sym("x0", ocp.nx)
    U = ca.MX.sym("U", ocp.nu, ocp.N)
    acc = ca.Function("hc_acc", [x, u], [f(x, u)]).mapaccum("hc_mapaccum", ocp.N)
    Xn = acc(x0, U)
    X = ca.horzcat(x0, Xn)
    _, L = step.map(ocp.N)(X[:, : ocp.N], U)
    return ca.Function("hc_rollout", [x0, U], [ca.densify(X), ca.densify(L)], ["x0", "U"],
                       ["X", "l"])

