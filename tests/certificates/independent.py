"""An evaluator of the paper's pointwise ratios written separately from hcmpc.

It reads only problem *data* (``A, B, Q, R``, the sets ``U, X1, X2`` and the
horizons ``N, Ntilde``) and shares no code with the library's condensing, QP
backends, decomposition, ratios or certificates. Every problem is laid out
stage-wise (multiple shooting: states *and* inputs are variables, the dynamics
are equality rows) and solved by qpOASES through CasADi's ``conic`` interface,
an active-set method whose answer solves the KKT system of its final working
set exactly up to round-off (the library's default backend is DAQP on a
condensed layout). OSQP at ``eps = 1e-11`` with polishing is available as a
second, unrelated solver to cross-check qpOASES.

The problems (Section II of the paper):

.. math::

    V_M^{K}(x) = \\min \\sum_{n=0}^{M-1} x_n' Q x_n + u_n' R u_n \\quad
    \\text{s.t. } x_0 = x,\\ x_{n+1} = A x_n + B u_n,\\ u_n \\in U,\\
    x_1..x_{M-K+1} \\in X_1,\\ x_{M-K+2}..x_M \\in X_2

(eq:VN_Ntilde, no terminal cost) and ``V_M`` with ``X_2`` on every predicted
state (eq:VN). At a state ``x_k`` of ``X1`` the ratios are

=================== ====================================================== ===========
key                 ratio                                                  paper
=================== ====================================================== ===========
``rdp``             ``[V_N^Nt(x_k) - V_N^Nt(x_{k+1})] / lambda_0``         eq:dyn_prog
``implicit_alpha``  ``[V_Nt^Nt(x_s) - V_{Nt-1}(x_s)] / lambda_0``          opt_alpha
``implicit_omega``  ``[V_Nt^Nt(x_p) - V_{Nt-1}(x_p)] / lambda_0``          opt_omega
``delta``           ``[V_Nt^Nt(x_s) - V_Nt(x_s)] / V_Nt(x_s)``             eq:VtildeVdiff1
``kappa``           ``lambda_0^+ / lambda_0``                              eq:kappa
=================== ====================================================== ===========

with ``x_{k+1} = x_h^*(1|x_k)``, ``x_s = x_h^*(N-Nt+1|x_k)``,
``x_p = x_h^*(N-Nt|x_{k+1})``, ``lambda_0 = l(x_k, u_h^*(0|x_k))`` and
``lambda_0^+ = l(x_{k+1}, u_h^*(0|x_{k+1}))``.

The module also carries the geometry the dense search needs (vertices, edges
and facets of a polytope in 2-D and 3-D, grids, a retraction onto ``X1``) and
the search itself (:func:`dense_search`).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize, minimize_scalar

#: ratio keys evaluated at every state
RATIO_KEYS = ("rdp", "implicit_alpha", "implicit_omega", "delta", "kappa")


# -- problem data ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Poly:
    """``{x : H x <= h}`` (bounded, with the origin in its interior for the retraction)."""

    H: np.ndarray
    h: np.ndarray

    @classmethod
    def box(cls, lower: Iterable[float], upper: Iterable[float]) -> Poly:
        lo = np.asarray(list(lower), float)
        hi = np.asarray(list(upper), float)
        n = lo.size
        return cls(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -lo]))

    @property
    def dim(self) -> int:
        return int(self.H.shape[1])

    def violation(self, x: np.ndarray) -> float:
        return float(np.max(self.H @ x - self.h))

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        return self.violation(np.asarray(x, float)) <= tol * (1.0 + float(np.max(np.abs(self.h))))

    def vertices(self, tol: float = 1e-9) -> np.ndarray:
        """Every vertex, by enumerating ``dim``-subsets of rows (fine for the small sets here)."""
        n = self.dim
        found: list[np.ndarray] = []
        for rows in itertools.combinations(range(self.H.shape[0]), n):
            M = self.H[list(rows)]
            if abs(np.linalg.det(M)) < 1e-12:
                continue
            v = np.linalg.solve(M, self.h[list(rows)])
            if self.contains(v, tol) and not any(np.linalg.norm(v - w) < 1e-8 for w in found):
                found.append(v)
        return np.array(found)

    def active(self, v: np.ndarray, tol: float = 1e-8) -> frozenset[int]:
        scale = 1.0 + float(np.max(np.abs(self.h)))
        return frozenset(np.flatnonzero(np.abs(self.H @ v - self.h) <= tol * scale).tolist())

    def faces(self, k: int) -> list[np.ndarray]:
        """The ``k``-dimensional faces (1: edges, ``dim - 1``: facets) as arrays of their vertices."""
        V = self.vertices()
        act = [self.active(v) for v in V]
        out: list[np.ndarray] = []
        seen: set[frozenset[int]] = set()
        for subset in itertools.combinations(range(len(V)), k + 1):
            common = frozenset.intersection(*(act[i] for i in subset))
            if not common:
                continue
            rank = np.linalg.matrix_rank(self.H[sorted(common)])
            if rank != self.dim - k:
                continue
            members = frozenset(i for i in range(len(V)) if common <= act[i])
            if members in seen:
                continue
            seen.add(members)
            out.append(V[sorted(members)])
        return out

    def retract(self, y: np.ndarray) -> np.ndarray:
        """``y`` scaled towards the origin onto the set (identity inside): onto and continuous."""
        y = np.asarray(y, float)
        s = self.H @ y
        pos = s > 0
        t = 1.0 if not np.any(pos) else min(1.0, float(np.min(self.h[pos] / s[pos])))
        return t * y

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        V = self.vertices()
        return V.min(axis=0), V.max(axis=0)


@dataclass(frozen=True)
class LQInstance:
    """The data of one HC-MPC problem family (linear dynamics, quadratic cost, polyhedral sets)."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    U: Poly
    X1: Poly
    X2: Poly
    N: int
    Ntilde: int

    @property
    def nx(self) -> int:
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        return int(self.B.shape[1])

    def stage(self, x: np.ndarray, u: np.ndarray) -> float:
        return float(x @ self.Q @ x + u @ self.R @ u)

    @classmethod
    def from_problem(cls, problem) -> LQInstance:
        """Read the data of an ``hcmpc.HCMPCProblem`` (matrices and set rows only)."""
        def rows(s) -> Poly:
            if hasattr(s, "lower"):
                return Poly.box(s.lower, s.upper)
            return Poly(np.asarray(s.H, float), np.asarray(s.h, float))

        return cls(np.asarray(problem.dynamics.A, float), np.asarray(problem.dynamics.B, float),
                   np.asarray(problem.cost.Q, float), np.asarray(problem.cost.R, float),
                   rows(problem.inputs), rows(problem.X1), rows(problem.X2),
                   int(problem.N), int(problem.Ntilde))


# -- stage-wise QPs -------------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet_stdout():
    """qpOASES prints a banner from C on first use; keep pytest's output clean."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


class SolveFailed(RuntimeError):
    """The QP solver did not report success."""


@dataclass
class Trajectory:
    value: float
    x: np.ndarray  # (M+1, nx)
    u: np.ndarray  # (M, nu)
    kkt: float = 0.0


class ShootingQP:
    """``min sum x'Qx + u'Ru`` over ``z = (x_0..x_M, u_0..u_{M-1})`` with per-step state sets.

    ``sets[n-1]`` constrains ``x_n`` (``n = 1..M``); ``x_0`` is fixed by its bounds. A solve
    that fails is retried with the state rows relaxed by each of ``RELAX`` (relative) in
    turn, which moves the value by far less than the tolerances of the checks; ``relaxed``
    counts them.
    """

    RELAX = (1e-10, 1e-9)

    def __init__(self, inst: LQInstance, sets: list[Poly], solver: str = "qpoases") -> None:
        self.inst, self.M, self.solver = inst, len(sets), solver
        nx, nu, M = inst.nx, inst.nu, len(sets)
        self.nz = (M + 1) * nx + M * nu
        xi = lambda n: slice(n * nx, (n + 1) * nx)
        ui = lambda n: slice((M + 1) * nx + n * nu, (M + 1) * nx + (n + 1) * nu)
        self.xi, self.ui = xi, ui
        Hs = np.zeros((self.nz, self.nz))
        for n in range(M):
            Hs[xi(n), xi(n)] = 2.0 * inst.Q
            Hs[ui(n), ui(n)] = 2.0 * inst.R
        blocks_A, lo, hi = [], [], []
        for n in range(M):  # x_{n+1} - A x_n - B u_n = 0
            row = np.zeros((nx, self.nz))
            row[:, xi(n + 1)] = np.eye(nx)
            row[:, xi(n)] = -inst.A
            row[:, ui(n)] = -inst.B
            blocks_A.append(row)
            lo.append(np.zeros(nx))
            hi.append(np.zeros(nx))
        for n in range(M):  # u_n in U
            row = np.zeros((inst.U.H.shape[0], self.nz))
            row[:, ui(n)] = inst.U.H
            blocks_A.append(row)
            lo.append(np.full(inst.U.h.size, -np.inf))
            hi.append(inst.U.h)
        for n, s in enumerate(sets, start=1):  # x_n in its set
            row = np.zeros((s.H.shape[0], self.nz))
            row[:, xi(n)] = s.H
            blocks_A.append(row)
            lo.append(np.full(s.h.size, -np.inf))
            hi.append(s.h)
        self.Hs = Hs
        self.Acon = np.vstack(blocks_A)
        self.lba = np.concatenate(lo)
        self.uba = np.concatenate(hi)
        # state rows relaxed by RELAX * (1 + max |h|) for a retry: on the boundary of a maximal
        # control invariant X1 the feasible sequences have zero margin, and round-off can make
        # the exact problem infeasible by ~1e-14
        n_fixed = M * nx + M * inst.U.h.size
        self.uba_relaxed = []
        for eps in self.RELAX:
            relax = np.zeros_like(self.uba)
            relax[n_fixed:] = eps * (1.0 + np.max(np.abs(self.uba[n_fixed:]), initial=0.0))
            self.uba_relaxed.append(self.uba + relax)
        self.relaxed = 0
        self._banner_shown = False
        if solver == "qpoases":
            opts = {"printLevel": "none", "error_on_fail": False, "terminationTolerance": 1e-12}
            with _quiet_stdout():
                self._qp = ca.conic("qp", "qpoases", {"h": ca.DM(Hs).sparsity(),
                                                      "a": ca.DM(self.Acon).sparsity()}, opts)
            self._H, self._A = ca.DM(Hs), ca.DM(self.Acon)
            self._g = ca.DM.zeros(self.nz)
            self._lba = ca.DM(self.lba)
        elif solver == "osqp":
            import osqp

            self._osqp_mod = osqp
        else:
            raise ValueError(f"unknown solver {solver!r}: expected 'qpoases' or 'osqp'")

    def _call(self, lbx: np.ndarray, ubx: np.ndarray, uba) -> dict:
        return self._qp(h=self._H, g=self._g, a=self._A, lba=self._lba, uba=uba,
                        lbx=lbx, ubx=ubx)

    def _bounds(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lbx = np.full(self.nz, -np.inf)
        ubx = np.full(self.nz, np.inf)
        lbx[self.xi(0)] = x0
        ubx[self.xi(0)] = x0
        return lbx, ubx

    def solve(self, x0: np.ndarray) -> Trajectory:
        try:
            return self._solve(x0, self.uba)
        except SolveFailed:
            self.relaxed += 1
            for uba in self.uba_relaxed:
                try:
                    return self._solve(x0, uba)
                except SolveFailed:
                    pass
            raise

    def _solve(self, x0: np.ndarray, uba: np.ndarray) -> Trajectory:
        x0 = np.asarray(x0, float).reshape(-1)
        if self.solver == "qpoases":
            lbx, ubx = self._bounds(x0)
            if not self._banner_shown:  # each qpOASES instance prints a banner at its first solve
                with _quiet_stdout():
                    res = self._call(lbx, ubx, ca.DM(uba))
                self._banner_shown = True
            else:
                res = self._call(lbx, ubx, ca.DM(uba))
            if not self._qp.stats()["success"]:
                raise SolveFailed(f"qpOASES: {self._qp.stats()['return_status']} at x = "
                                  f"{x0.tolist()}")
            z = np.asarray(res["x"]).reshape(-1)
            lam_a = np.asarray(res["lam_a"]).reshape(-1)
            lam_x = np.asarray(res["lam_x"]).reshape(-1)
            kkt = float(np.max(np.abs(self.Hs @ z + self.Acon.T @ lam_a + lam_x), initial=0.0))
        else:
            z = self._solve_osqp(x0, uba)
            kkt = float("nan")
        return self._trajectory(z, kkt)

    def _solve_osqp(self, x0: np.ndarray, uba: np.ndarray) -> np.ndarray:
        # x_0 = x0 as identity rows (OSQP has no separate variable bounds)
        fix = np.zeros((self.inst.nx, self.nz))
        fix[:, self.xi(0)] = np.eye(self.inst.nx)
        A = np.vstack([self.Acon, fix])
        lo = np.concatenate([self.lba, x0])
        hi = np.concatenate([uba, x0])
        lo = np.where(np.isinf(lo), -1e30, lo)
        solver = self._osqp_mod.OSQP()
        solver.setup(P=sp.csc_matrix(np.triu(self.Hs)), q=np.zeros(self.nz), A=sp.csc_matrix(A),
                     l=lo, u=hi, eps_abs=1e-11, eps_rel=1e-11, polishing=True, max_iter=200000,
                     verbose=False)
        res = solver.solve(raise_error=False)
        status = str(res.info.status).lower()
        if "solved" not in status or "inaccurate" in status:
            raise SolveFailed(f"OSQP: {res.info.status} at x = {x0.tolist()}")
        return np.asarray(res.x, float)

    def _trajectory(self, z: np.ndarray, kkt: float) -> Trajectory:
        inst, M = self.inst, self.M
        xs = np.array([z[self.xi(n)] for n in range(M + 1)])
        us = np.array([z[self.ui(n)] for n in range(M)])
        value = sum(inst.stage(xs[n], us[n]) for n in range(M))
        return Trajectory(float(value), xs, us, kkt)


# -- the ratios -----------------------------------------------------------------------------------
@dataclass
class PointRatios:
    """Every ratio at one state, and the nodes they were read from."""

    x: np.ndarray
    values: dict[str, float]
    denominators: dict[str, float]
    nodes: dict[str, np.ndarray] = field(default_factory=dict)
    kkt: float = 0.0


class RatioEvaluator:
    """The ratios of the module docstring at states of ``X1``, from the data of ``inst``."""

    def __init__(self, inst: LQInstance, solver: str = "qpoases") -> None:
        self.inst = inst
        N, Nt = inst.N, inst.Ntilde
        if not (N >= 3 and 2 <= Nt <= N - 1):
            raise ValueError(f"needs N >= 3 and 2 <= Ntilde <= N - 1, got ({N}, {Nt})")
        hc_sets = [inst.X1] * (N - Nt + 1) + [inst.X2] * (Nt - 1)
        self.hc = ShootingQP(inst, hc_sets, solver)                      # V_N^Nt
        self.tail = ShootingQP(inst, [inst.X1] + [inst.X2] * (Nt - 1), solver)  # V_Nt^Nt
        self.short = ShootingQP(inst, [inst.X2] * (Nt - 1), solver)       # V_{Nt-1}
        self.full = ShootingQP(inst, [inst.X2] * Nt, solver)              # V_Nt
        self.calls = 0

    def __call__(self, x: np.ndarray) -> PointRatios:
        inst, N, Nt = self.inst, self.inst.N, self.inst.Ntilde
        x = np.asarray(x, float).reshape(-1)
        hc = self.hc.solve(x)
        lam0 = inst.stage(hc.x[0], hc.u[0])
        x1, xs = hc.x[1], hc.x[N - Nt + 1]
        nxt = self.hc.solve(x1)
        lam0p = inst.stage(nxt.x[0], nxt.u[0])
        xp = nxt.x[N - Nt]
        tail_s, short_s, full_s = self.tail.solve(xs), self.short.solve(xs), self.full.solve(xs)
        tail_p, short_p = self.tail.solve(xp), self.short.solve(xp)
        self.calls += 1
        nums = {
            "rdp": hc.value - nxt.value,
            "implicit_alpha": tail_s.value - short_s.value,
            "implicit_omega": tail_p.value - short_p.value,
            "delta": tail_s.value - full_s.value,
            "kappa": lam0p,
        }
        dens = {"rdp": lam0, "implicit_alpha": lam0, "implicit_omega": lam0,
                "delta": full_s.value, "kappa": lam0}
        values = {k: (nums[k] / dens[k] if dens[k] > 0 else float("nan")) for k in RATIO_KEYS}
        kkt = max(t.kkt for t in (hc, nxt, tail_s, short_s, full_s, tail_p, short_p))
        return PointRatios(x, values, dens, {"x1": x1, "xs": xs, "xp": xp}, kkt)


#: smallest denominator a ratio is read with (below it the quotient is round-off)
MIN_DENOMINATOR = {"delta": 1e-8}


# -- what each certificate claims -----------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """A certificate as a claim about the ratios.

    With ``c(x) = transform(ratio(x))``: ``side == "inf"`` claims ``value <= c(x)`` at every
    state of ``X1 \\ {0}``; ``side == "sup"`` claims ``value >= c(x)``.
    """

    name: str
    ratio: str
    side: str
    transform: Callable[[float], float]

    def c(self, r: PointRatios) -> float:
        return self.transform(r.values[self.ratio])

    def usable(self, r: PointRatios) -> bool:
        """The denominator is clear of round-off (``V_Nt(x_s)`` of delta vanishes at ``x_s = 0``)."""
        return r.denominators[self.ratio] > MIN_DENOMINATOR.get(self.ratio, 1e-12) and \
            math.isfinite(self.c(r))


CLAIMS: dict[str, Claim] = {
    "alpha_rdp": Claim("alpha_rdp", "rdp", "inf", lambda v: v),
    "omega_rdp": Claim("omega_rdp", "rdp", "inf", lambda v: 1.0 - v),
    "alpha_implicit": Claim("alpha_implicit", "implicit_alpha", "inf", lambda v: 1.0 - v),
    "omega_implicit": Claim("omega_implicit", "implicit_omega", "inf", lambda v: v),
    "delta": Claim("delta", "delta", "sup", lambda v: v),
    "kappa": Claim("kappa", "kappa", "inf", lambda v: v),
}


# -- the dense search -----------------------------------------------------------------------------
def grid(X: Poly, per_axis: int) -> np.ndarray:
    """A regular grid over the bounding box of ``X``, kept where it lies in ``X``."""
    lo, hi = X.bounding_box()
    axes = [np.linspace(a, b, per_axis) for a, b in zip(lo, hi, strict=True)]
    pts = np.array(list(itertools.product(*axes)))
    return np.array([p for p in pts if X.contains(p)])


def face_points(X: Poly, per_edge: int, per_facet: int, rng: np.random.Generator) -> np.ndarray:
    """Every vertex, ``per_edge`` points on every edge, ``per_facet`` points on every 2-D face."""
    pts = [v for v in X.vertices()]
    for edge in X.faces(1):
        a, b = edge[0], edge[-1]
        for t in np.linspace(0.0, 1.0, per_edge + 2)[1:-1]:
            pts.append((1 - t) * a + t * b)
    if X.dim >= 3:
        for facet in X.faces(X.dim - 1):
            c = facet.mean(axis=0)
            pts.append(c)
            for _ in range(per_facet):
                w = rng.dirichlet(np.ones(len(facet)))
                pts.append(w @ facet)
            for v in facet:  # rays from the centre towards each vertex
                for t in (0.25, 0.5, 0.75, 0.9):
                    pts.append(c + t * (v - c))
    return np.array(pts)


def origin_rays(X: Poly, scales: Iterable[float] = (1e-3, 0.05, 0.3)) -> np.ndarray:
    """Points ``t v`` towards every vertex ``v`` (near the origin the ratios are constant on rays)."""
    return np.array([t * v for v in X.vertices() for t in scales])


@dataclass
class SearchResult:
    """The worst state found for each claim and every evaluated state's ratios."""

    worst: dict[str, tuple[float, np.ndarray]]
    evaluated: int
    max_kkt: float
    failures: list[str]


class Tracker:
    """Evaluate states, remember the extreme ``c(x)`` of each claim."""

    def __init__(self, ev: RatioEvaluator, claims: dict[str, Claim], min_norm: float) -> None:
        self.ev, self.claims, self.min_norm = ev, claims, min_norm
        self.worst: dict[str, tuple[float, np.ndarray]] = {}
        self.records: list[PointRatios] = []
        self.failures: list[str] = []
        self.max_kkt = 0.0

    def better(self, claim: Claim, a: float, b: float) -> bool:
        return a < b if claim.side == "inf" else a > b

    def evaluate(self, x: np.ndarray) -> PointRatios | None:
        x = np.asarray(x, float)
        if np.linalg.norm(x) < self.min_norm:
            return None
        try:
            r = self.ev(x)
        except SolveFailed as err:
            self.failures.append(str(err))
            return None
        self.records.append(r)
        self.max_kkt = max(self.max_kkt, r.kkt)
        for name, claim in self.claims.items():
            if not claim.usable(r):
                continue
            cx = claim.c(r)
            if name not in self.worst or self.better(claim, cx, self.worst[name][0]):
                self.worst[name] = (cx, x.copy())
        return r

    def objective(self, claim: Claim) -> Callable[[np.ndarray], float]:
        """Minimised by the local search: ``c(x)`` for an inf claim, ``-c(x)`` for a sup claim."""
        def f(x: np.ndarray) -> float:
            r = self.evaluate(x)
            if r is None or not claim.usable(r):
                return 1e6
            cx = claim.c(r)
            return cx if claim.side == "inf" else -cx
        return f


def _local_search(f: Callable[[np.ndarray], float], X: Poly, edges: list, starts: list,
                  scale: float, nm_evals: int, edge_evals: int) -> None:
    """Nelder-Mead on ``f(retract(y))`` (a coarse then a fine simplex) and edge line searches."""
    g = lambda y: f(X.retract(y))
    for x0 in starts:
        x = x0
        for step, evals in ((0.05 * scale, nm_evals), (1e-4 * scale, max(nm_evals // 2, 10))):
            simplex = np.vstack([x] + [x + step * e for e in np.eye(X.dim)])
            res = minimize(g, x, method="Nelder-Mead",
                           options={"initial_simplex": simplex, "maxfev": evals, "xatol": 1e-12,
                                    "fatol": 1e-14})
            x = X.retract(res.x)
        for a, b in edges:  # the start lies on this edge: search along it
            d = b - a
            t0 = float(np.dot(x0 - a, d) / np.dot(d, d))
            if 0 <= t0 <= 1 and np.linalg.norm(a + t0 * d - x0) < 1e-9 * (1 + scale):
                h = lambda t, a=a, d=d: f(a + t * d)
                minimize_scalar(h, bounds=(max(0.0, t0 - 0.2), min(1.0, t0 + 0.2)),
                                method="bounded", options={"maxiter": edge_evals, "xatol": 1e-12})


def dense_search(inst: LQInstance, claims: dict[str, Claim], *, per_axis: int = 15,
                 per_edge: int = 12, per_facet: int = 12, starts: int = 3, nm_evals: int = 60,
                 edge_evals: int = 25, seed: int = 0, extra: Iterable[np.ndarray] = (),
                 solver: str = "qpoases") -> SearchResult:
    """Grid, vertices, edges and faces of ``X1``, extra states, then local searches.

    The local searches start from the ``starts`` worst evaluated states of each claim:
    Nelder-Mead on ``c(retract(y))`` (the retraction lets the simplex ride the boundary
    of ``X1``) and, for states on an edge of ``X1``, a bounded scalar search along it.
    """
    rng = np.random.default_rng(seed)
    ev = RatioEvaluator(inst, solver)
    scale = float(np.max(np.abs(inst.X1.bounding_box())))
    tr = Tracker(ev, claims, min_norm=1e-6 * scale)
    X = inst.X1
    base = [*grid(X, per_axis), *face_points(X, per_edge, per_facet, rng), *origin_rays(X),
            *extra]
    for p in base:
        tr.evaluate(p)
    edges = [(e[0], e[-1]) for e in X.faces(1)]
    for claim in claims.values():
        ranked = sorted(((claim.c(r) if claim.side == "inf" else -claim.c(r), i)
                         for i, r in enumerate(tr.records) if claim.usable(r)))
        starts_x = [tr.records[i].x for _, i in ranked[:starts]]
        _local_search(tr.objective(claim), X, edges, starts_x, scale, nm_evals, edge_evals)
    return SearchResult(dict(tr.worst), len(tr.records), tr.max_kkt, tr.failures)


# -- random instances (hcmpc builds the problem and the invariant set; nothing else) -------------
@dataclass(frozen=True)
class Case:
    """A seeded random HC-MPC instance.

    ``x1``: ``"box"`` (a box made invariant by sizing ``U``; ``"tight-box"``: ``U`` only
    1.0001-1.01 times the smallest that holds it, so boundary states have almost no input
    margin), ``"cis"`` (the maximal control
    invariant subset of a rotated box or random polytope, by
    ``hcmpc.sets.invariant.control_invariant_set``) or ``"polytope"`` (a rotated box or random
    polytope made invariant by construction: ``A + B K`` maps it into itself).
    """

    seed: int
    nx: int
    nu: int
    N: int
    Ntilde: int
    x1: str = "box"

    @property
    def label(self) -> str:
        return f"{self.x1}-nx{self.nx}-nu{self.nu}-N{self.N}-Nt{self.Ntilde}-s{self.seed}"


class NoInstance(RuntimeError):
    """No invariant X1 was found for this seed within the attempts."""


def _random_pd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    M = rng.normal(size=(n, n))
    S = M @ M.T / n
    S = S / np.max(np.linalg.eigvalsh(S))
    return lo * np.eye(n) + (hi - lo) * S


def _rotation(rng: np.random.Generator, n: int) -> np.ndarray:
    Qm, Rm = np.linalg.qr(rng.normal(size=(n, n)))
    return Qm * np.sign(np.diag(Rm))


def holds(A: np.ndarray, B: np.ndarray, X: Poly, U: Poly) -> bool:
    """Every vertex ``v`` of ``X`` has ``u in U`` with ``A v + B u in X`` (one LP each)."""
    from scipy.optimize import linprog

    nu = B.shape[1]
    for v in X.vertices():
        res = linprog(np.zeros(nu), A_ub=np.vstack([X.H @ B, U.H]),
                      b_ub=np.concatenate([X.h - X.H @ A @ v, U.h]), bounds=[(None, None)] * nu,
                      method="highs")
        if res.status != 0:
            return False
    return True


def _random_polytope(rng: np.random.Generator, nx: int, widths: np.ndarray) -> Poly:
    if rng.uniform() < 0.5:  # a rotated box
        Rot = _rotation(rng, nx)
        return Poly(np.vstack([Rot.T, -Rot.T]), np.concatenate([widths, widths]))
    m = nx + 2 + int(rng.integers(0, 3))
    H = np.vstack([rng.normal(size=(m, nx)), np.eye(nx), -np.eye(nx)])
    H /= np.linalg.norm(H, axis=1, keepdims=True)
    return Poly(H, rng.uniform(0.7, 1.6, size=H.shape[0]))


def build_problem(case: Case, attempts: int = 60):
    """The ``hcmpc.HCMPCProblem`` of ``case``; ``X1`` passes ``check_control_invariance``."""
    from hcmpc import Box, HCMPCProblem, LinearDynamics, Polytope, QuadraticCost
    from hcmpc.checks import check_control_invariance
    from hcmpc.exceptions import HCMPCError
    from hcmpc.sets.invariant import InvariantSetOptions, control_invariant_set

    rng = np.random.default_rng(case.seed)
    nx, nu = case.nx, case.nu
    for _ in range(attempts):
        B = rng.normal(size=(nx, nu))
        Q = _random_pd(rng, nx, 0.3, 3.0)
        R = _random_pd(rng, nu, 0.1, 3.0)
        widths = rng.uniform(0.6, 2.0, size=nx)
        if case.x1 == "polytope":  # invariant by construction under u = K x
            P = _random_polytope(rng, nx, widths)
            K = rng.normal(size=(nu, nx))
            E = rng.normal(size=(nx, nx))
            lam = rng.uniform(0.3, 0.8)
            for _ in range(40):
                Acl = lam * np.eye(nx) + E
                if holds(Acl, np.zeros((nx, 1)), P, Poly.box([0.0], [0.0])):
                    break
                E *= 0.7
            A = Acl - B @ K
            KV = P.vertices() @ K.T
            U = Box(KV.min(axis=0) * rng.uniform(1.02, 1.3), KV.max(axis=0) * rng.uniform(1.02, 1.3))
            X1 = Polytope(P.H, P.h, name="X1")
            outer = np.max(np.abs(P.vertices()), axis=0)
        else:
            A = np.eye(nx) + 0.4 * rng.normal(size=(nx, nx))
            A = A * rng.uniform(0.95, 1.3) / max(abs(np.linalg.eigvals(A)))
        if case.x1 in ("box", "tight-box"):  # the smallest scaled U holding the box, enlarged
            Xb = Poly.box(-widths, widths)
            ub = lambda s: Poly.box([-s] * nu, [s] * nu)
            hi = 20.0
            if not holds(A, B, Xb, ub(hi)):
                continue
            lo = 0.0
            for _ in range(25):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if holds(A, B, Xb, ub(mid)) else (mid, hi)
            f = (1.05, 1.3) if case.x1 == "box" else (1.0001, 1.01)
            U = Box(-hi * rng.uniform(*f, size=nu), hi * rng.uniform(*f, size=nu))
            X1 = Box(-widths, widths, name="X1")
            outer = widths
        elif case.x1 == "cis":
            u_max = rng.uniform(0.4, 1.5, size=nu)
            U = Box(-u_max, u_max)
            cand = _random_polytope(rng, nx, widths)
            try:
                res = control_invariant_set(LinearDynamics(A, B), Polytope(cand.H, cand.h), U,
                                            InvariantSetOptions(max_iterations=25, max_facets=14))
            except HCMPCError:
                continue
            if not res.verified or res.n_facets > 12:
                continue
            X1 = res.polytope("X1")
            outer = np.max(np.abs(Poly(res.H, res.h).vertices()), axis=0)
            if np.min(outer) < 0.1:
                continue
        elif case.x1 != "polytope":
            raise ValueError(f"unknown X1 kind {case.x1!r}")
        X2 = Box(-2.5 * outer, 2.5 * outer, name="X2")
        problem = HCMPCProblem(LinearDynamics(A, B), QuadraticCost(Q, R), U, X1, X2, case.N,
                               case.Ntilde)
        if check_control_invariance(problem).invariant is not True:
            continue
        return problem
    raise NoInstance(f"no control invariant X1 for {case.label} in {attempts} attempts")


_CERTIFIED: dict[Case, tuple] = {}


def certified_case(case: Case) -> tuple:
    """``(problem, HCMPC, report)`` of ``case`` with ``certify(..., simulate=False)``, cached.

    Both cross-check test files read the same reports (one certification per case and
    pytest process).
    """
    if case not in _CERTIFIED:
        from hcmpc import HCMPC
        from hcmpc.certificates import certify

        problem = build_problem(case)
        mpc = HCMPC(problem)
        _CERTIFIED[case] = (problem, mpc, certify(mpc, simulate=False))
    return _CERTIFIED[case]
