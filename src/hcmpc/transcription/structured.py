"""The stage-interleaved NLP of the fast NLP backends (``fatrop``, ``ipopt-compiled``, ``rti``).

One transcription strategy over :class:`~hcmpc.transcription.layout.StageLayout`,
in the layout that OCP-structured solvers (fatrop, HPIPM) require,

.. math::

    w = [x_0, u_0, x_1, u_1, \\dots, x_{N-1}, u_{N-1}, x_N], \\qquad
    g = [\\,d_0,\\; c_0,\\; d_1,\\; c_1,\\; \\dots,\\; d_{N-1},\\; c_{N-1},\\; c_N\\,],

with the gap ``d_k = x_{k+1} - f(x_k, u_k)`` (fatrop insists on this sign),
the initial-state row ``x_0 - p = 0`` at the head of ``c_0`` and ``c_k`` the
path rows of stage ``k`` (``c_k <= 0``; the layout's own and linked rows and
the rows of a polytopic input set). Bounds are the layout's. Derivatives are
written per stage in SX (``jac f``, ``jac c``, ``grad l`` and the Hessian of
the stage Lagrangian; :mod:`hcmpc.transcription.stage_kernels`), mapped over each run of identical stages and
assembled block-sparse in MX, so the generated C code grows linearly with
``N``. The RTI QP data and the rollout are in
:mod:`hcmpc.transcription.structured_qp`; compiling goes through the one
compile cache (:mod:`hcmpc.compilation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hcmpc.problem import OptimalControlProblem
from hcmpc.transcription.layout import StageLayout
from hcmpc.transcription.stage_kernels import (
    DynamicsFunctions,
    StageFunctions,
    dynamics_functions,
    stage_functions,
)

#: stand-in for an infinite bound in QP data (HPIPM's own default)
QP_INF = 1e8


@dataclass(eq=False)
class StructuredOCP:
    """An :class:`OptimalControlProblem` in the stage-interleaved layout of fatrop/HPIPM.

    See the module docstring for the layout. Construction builds the SX stage
    kernels; :meth:`nlp_functions` and :meth:`qp_function` assemble them.
    """

    problem: OptimalControlProblem
    N: int = field(init=False)
    nx: int = field(init=False)
    nu: int = field(init=False)
    nw: int = field(init=False)
    x_index: np.ndarray = field(init=False)  # (N+1, nx) into w
    u_index: np.ndarray = field(init=False)  # (N, nu) into w
    lbw: np.ndarray = field(init=False)
    ubw: np.ndarray = field(init=False)
    path_rows: list[int] = field(init=False)  # c_k rows per stage k = 0..N (without init)
    ng_stage: list[int] = field(init=False)  # fatrop's ng: path rows incl. the init rows
    lbg: np.ndarray = field(init=False)
    ubg: np.ndarray = field(init=False)
    equality: list[bool] = field(init=False)
    stage_of_row: np.ndarray = field(init=False)  # predicted-state index per g row
    label_of_row: tuple[str, ...] = field(init=False)
    groups: list[tuple[int, int, StageFunctions]] = field(init=False)  # runs [k0, k1)
    dyn: DynamicsFunctions = field(init=False)
    layout: StageLayout = field(init=False)

    def __post_init__(self) -> None:
        p = self.problem
        N, nx, nu = p.N, p.nx, p.nu
        self.N, self.nx, self.nu = N, nx, nu
        nxu = nx + nu
        self.nw = N * nxu + nx
        self.x_index = np.array([k * nxu + np.arange(nx) for k in range(N + 1)])
        self.u_index = np.array([k * nxu + nx + np.arange(nu) for k in range(N)])
        layout = self.layout = StageLayout(p)
        self._polytope_inputs = layout.polytope_inputs
        lbw = np.full(self.nw, -np.inf)
        ubw = np.full(self.nw, np.inf)
        lbw[self.x_index[1:]], ubw[self.x_index[1:]] = layout.lbx[1:], layout.ubx[1:]
        lbw[self.u_index], ubw[self.u_index] = layout.lbu, layout.ubu
        self.lbw, self.ubw = lbw, ubw
        stages = layout.stages
        f = p.dynamics.casadi_function()
        l = p.cost.casadi_function()
        cache: dict[tuple, StageFunctions] = {}
        self.groups = []
        for k0, k1 in layout.runs():
            key = layout.stage_key(k0)
            if key not in cache:
                cache[key] = stage_functions(stages[k0], k0 == N, f, nx, nu, p.inputs)
            self.groups.append((k0, k1, cache[key]))
        self.dyn = dynamics_functions(f, l, nx, nu)
        self.path_rows = [0] * (N + 1)
        for k0, k1, fun in self.groups:
            for k in range(k0, k1):
                self.path_rows[k] = fun.rows
        self.ng_stage = [self.path_rows[0] + nx] + self.path_rows[1:]
        lbg, ubg, eq, stage_row, label_row = [], [], [], [], []
        row_labels = {k: fun.labels for k0, k1, fun in self.groups for k in range(k0, k1)}
        for k in range(N + 1):
            if k < N:
                lbg += [0.0] * nx
                ubg += [0.0] * nx
                eq += [True] * nx
                stage_row += [k + 1] * nx
                label_row += ["dynamics"] * nx
            if k == 0:
                lbg += [0.0] * nx
                ubg += [0.0] * nx
                eq += [True] * nx
                stage_row += [0] * nx
                label_row += ["initial state"] * nx
            for offset, label in row_labels[k]:
                lbg.append(-np.inf)
                ubg.append(0.0)
                eq.append(False)
                stage_row.append(k + offset)
                label_row.append(label)
        self.lbg = np.array(lbg)
        self.ubg = np.array(ubg)
        self.equality = eq
        self.stage_of_row = np.array(stage_row, dtype=int)
        self.label_of_row = tuple(label_row)

    # --------------------------------------------------------------------- assembly helpers
    def split(self, w: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
        nxu = self.nx + self.nu
        Wm = ca.reshape(w[: self.N * nxu], nxu, self.N)
        return Wm[: self.nx, :], Wm[self.nx :, :], w[self.N * nxu :]

    def stage_values(self, w: ca.MX, derivatives: bool) -> dict[str, list]:
        """Per-stage values (and Jacobians) of f, c and l at ``w``: slices of mapped calls."""
        N, nx, nu = self.N, self.nx, self.nu
        nxu = nx + nu
        Xs, Us, XN = self.split(w)
        keys = ("F", "l", "c", "JF", "gl", "Jc") if derivatives else ("F", "l", "c")
        out: dict[str, list] = {key: [None] * (N + 1) for key in keys}
        F, L = self.dyn.val.map(N)(Xs, Us)
        if derivatives:
            JF, GL = self.dyn.jac.map(N)(Xs, Us)
        for k in range(N):
            out["F"][k] = F[:, k]
            out["l"][k] = L[:, k]
            if derivatives:
                out["JF"][k] = JF[:, k * nxu : (k + 1) * nxu]
                out["gl"][k] = GL[:, k]
        for k0, k1, fun in self.groups:
            n, r = k1 - k0, fun.rows
            if k0 == N:
                out["c"][N] = fun.val(XN) if r else ca.MX(0, 1)
                if derivatives:
                    out["Jc"][N] = fun.jac(XN) if r else ca.MX(0, nx)
                continue
            C = fun.val.map(n)(Xs[:, k0:k1], Us[:, k0:k1]) if r else ca.MX(0, n)
            JC = fun.jac.map(n)(Xs[:, k0:k1], Us[:, k0:k1]) if r and derivatives \
                else ca.MX(0, n * nxu)
            for i in range(n):
                k = k0 + i
                out["c"][k] = C[:, i] if r else ca.MX(0, 1)
                if derivatives:
                    out["Jc"][k] = JC[:, i * nxu : (i + 1) * nxu] if r else ca.MX(0, nxu)
        return out

    def hessian_blocks(self, w: ca.MX, sig: ca.MX | None, lam_dyn: list | None,
                        mu: list | None) -> list[ca.MX]:
        """Lagrangian Hessian blocks per stage (``sig is None``: Gauss-Newton cost Hessian)."""
        N, nx, nu = self.N, self.nx, self.nu
        nxu = nx + nu
        Xs, Us, XN = self.split(w)
        if sig is None or lam_dyn is None or mu is None:
            Hd = self.dyn.gn.map(N)(Xs, Us)
            blocks = ca.horzsplit(Hd, nxu) if N > 1 else [Hd]
            return [*blocks, ca.MX(nx, nx)]
        Hd = self.dyn.hess.map(N)(Xs, Us, ca.repmat(sig, 1, N), ca.horzcat(*lam_dyn))
        blocks = ca.horzsplit(Hd, nxu) if N > 1 else [Hd]
        blocks.append(ca.MX(nx, nx))
        for k0, k1, fun in self.groups:
            n = k1 - k0
            if not fun.rows:
                continue
            if k0 == N:
                blocks[N] = blocks[N] + fun.hess(XN, mu[N])
                continue
            Hc = fun.hess.map(n)(Xs[:, k0:k1], Us[:, k0:k1], ca.horzcat(*mu[k0:k1]))
            parts = ca.horzsplit(Hc, nxu) if n > 1 else [Hc]
            for i, part in enumerate(parts):
                blocks[k0 + i] = blocks[k0 + i] + part
        return blocks

    def row_block(self, block: ca.MX, col: int, width: int) -> ca.MX:
        """``block`` placed at column ``col`` of a row block spanning ``w``."""
        parts = []
        if col:
            parts.append(ca.MX(block.shape[0], col))
        parts.append(block)
        rest = self.nw - col - width
        if rest:
            parts.append(ca.MX(block.shape[0], rest))
        return ca.horzcat(*parts)

    # --------------------------------------------------------------------- NLP
    def nlp_functions(self) -> dict[str, ca.Function]:
        """The NLP oracle in the names/signatures ``nlpsol`` loads from a library.

        ``nlp``, ``nlp_f``, ``nlp_g``, ``nlp_grad_f`` (gradient only, as fatrop
        expects), ``nlp_grad``, ``nlp_jac_g``, ``nlp_hess_l`` (full symmetric),
        plus ``hc_jac_g``, ``hc_grad_f`` and ``hc_hess_lag`` (upper triangle)
        in the form IPOPT takes as the ``jac_g``/``grad_f``/``hess_lag`` options.
        """
        N, nx, nu = self.N, self.nx, self.nu
        nxu = nx + nu
        ng = self.lbg.size
        w = ca.MX.sym("x", self.nw)
        p = ca.MX.sym("p", nx)
        sig = ca.MX.sym("lam_f")
        lg = ca.MX.sym("lam_g", ng)
        Xs, _Us, XN = self.split(w)
        Xall = ca.horzcat(Xs, XN)
        val = self.stage_values(w, derivatives=True)
        g_parts, J_parts = [], []
        lam_dyn, mu = [], []
        row = 0
        eye = ca.MX(ca.DM.eye(nx))
        for k in range(N + 1):
            if k < N:
                g_parts.append(Xall[:, k + 1] - val["F"][k])
                J_parts.append(self.row_block(ca.horzcat(-val["JF"][k], eye), k * nxu, nxu + nx))
                lam_dyn.append(lg[row : row + nx])
                row += nx
            if k == 0:
                g_parts.append(Xall[:, 0] - p)
                J_parts.append(self.row_block(eye, 0, nx))
                init_rows = (row, row + nx)
                row += nx
            r = self.path_rows[k]
            if r:
                g_parts.append(val["c"][k])
                width = nxu if k < N else nx
                J_parts.append(self.row_block(val["Jc"][k], k * nxu, width))
            mu.append(lg[row : row + r])
            row += r
        # vector outputs must be dense: the fatrop interface reads them as dense arrays (a
        # structurally zero x_N part in grad_f shifts the entries and corrupts the gradient)
        g = ca.densify(ca.vertcat(*g_parts))
        Jg = ca.vertcat(*J_parts)
        f = ca.densify(sum(val["l"][k] for k in range(N)))
        grad_f = ca.densify(ca.vertcat(*[val["gl"][k] for k in range(N)], ca.MX(nx, 1)))
        Hfull = ca.diagcat(*self.hessian_blocks(w, sig, lam_dyn, mu))
        grad_lag = ca.densify(sig * grad_f + ca.mtimes(Jg.T, lg))
        grad_p = ca.densify(-lg[init_rows[0] : init_rows[1]])
        names_xp = ["x", "p"]
        names_l = ["x", "p", "lam_f", "lam_g"]
        return {
            "nlp": ca.Function("nlp", [w, p], [f, g], names_xp, ["f", "g"]),
            "nlp_f": ca.Function("nlp_f", [w, p], [f], names_xp, ["f"]),
            "nlp_g": ca.Function("nlp_g", [w, p], [g], names_xp, ["g"]),
            "nlp_grad_f": ca.Function("nlp_grad_f", [w, p], [grad_f], names_xp, ["grad_f_x"]),
            "nlp_grad": ca.Function("nlp_grad", [w, p, sig, lg], [f, g, grad_lag, grad_p], names_l,
                                    ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [w, p], [g, Jg], names_xp, ["g", "jac_g_x"]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [w, p, sig, lg], [grad_lag, Hfull], names_l,
                                      ["grad_gamma_x", "hess_gamma_x_x"]),
            "hc_jac_g": ca.Function("hc_jac_g", [w, p], [g, Jg], names_xp, ["g", "jac_g_x"]),
            "hc_grad_f": ca.Function("hc_grad_f", [w, p], [f, grad_f], names_xp,
                                     ["f", "grad_f_x"]),
            "hc_hess_lag": ca.Function("hc_hess_lag", [w, p, sig, lg], [ca.triu(Hfull)], names_l,
                                       ["hess_gamma_x_x"]),
        }

    def nlp_dict(self) -> dict:
        """Symbolic ``{x, p, f, g}`` (the interpreted fallback of the compiled oracle)."""
        fun = self.nlp_functions()["nlp"]
        w = ca.MX.sym("x", self.nw)
        p = ca.MX.sym("p", self.nx)
        f, g = fun(w, p)
        return {"x": w, "p": p, "f": f, "g": g}

    def fatrop_structure(self) -> dict:
        """fatrop's manual structure options for this layout."""
        return {
            "structure_detection": "manual",
            "N": self.N,
            "nx": [self.nx] * (self.N + 1),
            "nu": [self.nu] * self.N + [0],
            "ng": list(self.ng_stage),
            "equality": list(self.equality),
        }

    # --------------------------------------------------------------------- packing
    def pack(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        w = np.empty(self.nw)
        w[self.x_index] = states
        w[self.u_index] = inputs
        return w

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return w[self.x_index], w[self.u_index]

    def worst_violation(self, g: np.ndarray, w: np.ndarray) -> tuple[int, str, float]:
        """(predicted state, label, amount) of the most violated row or bound."""
        viol = np.maximum(g - self.ubg, self.lbg - g)
        viol = np.where(np.isfinite(viol), viol, 0.0)
        bviol = np.maximum(w - self.ubw, self.lbw - w)
        bviol = np.where(np.isfinite(bviol), bviol, 0.0)
        i = int(np.argmax(viol)) if viol.size else 0
        j = int(np.argmax(bviol))
        if viol.size and viol[i] >= bviol[j]:
            return int(self.stage_of_row[i]), self.label_of_row[i], float(viol[i])
        k = j // (self.nx + self.nu)
        is_u = k < self.N and j - k * (self.nx + self.nu) >= self.nx
        return k, "U" if is_u else "X (bounds)", float(bviol[j])

    # --------------------------------------------------------------------- RTI QP, rollout
    def qp_function(self) -> ca.Function:
        """The RTI QP data (:func:`hcmpc.transcription.structured_qp.qp_function`)."""
        from hcmpc.transcription.structured_qp import qp_function

        return qp_function(self)

    def hpipm_structure(self) -> dict:
        """HPIPM's structure options (``nu`` has a trailing 0: casadi checks ``N+1`` entries)."""
        return {"N": self.N, "nx": [self.nx] * (self.N + 1), "nu": [self.nu] * self.N + [0],
                "ng": list(self.path_rows)}

    def rollout_function(self) -> ca.Function:
        """The forward pass (:func:`hcmpc.transcription.structured_qp.rollout_function`)."""
        from hcmpc.transcription.structured_qp import rollout_function

        return rollout_function(self)
