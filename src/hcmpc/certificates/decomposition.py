"""Pointwise decomposition: everything the bounds read at one state ``x_k``.

For ``x_k`` the HC optimiser gives the stage costs ``lambda_n``
(eq:brkdwn), the successor ``x_{k+1} = x_h^*(1|x_k)``, the switching state
``x_s = x_h^*(N-Ntilde+1|x_k)`` and, from the HC optimiser at ``x_{k+1}``,
``x_p = x_h^*(N-Ntilde|x_{k+1})`` and ``lambda_n^+``. At ``x_s`` and ``x_p``
the auxiliary values ``V_Ntilde^Ntilde``, ``V_{Ntilde-1}`` and ``V_Ntilde``
are solved with their optimal trajectories.

Each ratio a certificate extremises is a named function of a decomposition
returning ``(numerator, denominator)``, or ``None`` where a needed auxiliary
problem failed (the reason is in :attr:`PointwiseDecomposition.failures`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from hcmpc.controller import HCMPC
from hcmpc.solution import Solution, Status

Ratio = tuple[float, float]


@dataclass(frozen=True)
class PointwiseDecomposition:
    """Open-loop quantities at one state; see the module docstring."""

    N: int
    Ntilde: int
    x: np.ndarray
    hc: Solution
    hc_next: Solution | None = None
    tail_s: Solution | None = None
    short_s: Solution | None = None
    uc_s: Solution | None = None
    tail_p: Solution | None = None
    short_p: Solution | None = None
    uc_p: Solution | None = None
    c2_values: np.ndarray | None = None
    lcss_values: np.ndarray | None = None
    lcss_head: tuple[float, float] | None = None
    failures: tuple[str, ...] = field(default_factory=tuple)

    @property
    def lambdas(self) -> np.ndarray:
        """``lambda_n = l(x_h^*(n|x_k), u_h^*(n|x_k))``, ``n = 0..N-1``."""
        return self.hc.stage_costs

    @property
    def lambda0(self) -> float:
        return float(self.hc.stage_costs[0])

    @property
    def x_next(self) -> np.ndarray:
        return self.hc.states[1]

    @property
    def x_s(self) -> np.ndarray:
        """Switching state ``x_h^*(N-Ntilde+1|x_k)``."""
        return self.hc.states[self.N - self.Ntilde + 1]

    @property
    def x_p(self) -> np.ndarray | None:
        """``x_h^*(N-Ntilde|x_{k+1})``."""
        return None if self.hc_next is None else self.hc_next.states[self.N - self.Ntilde]

    @property
    def value(self) -> float:
        return self.hc.value


def _guess(states: np.ndarray, inputs: np.ndarray, horizon: int) -> Solution:
    """An initial guess of ``horizon`` steps from a (possibly shorter) trajectory piece.

    Pieces of the HC optimiser are optimal or nearly so for the auxiliary
    problems (Lemmas 2 and 6), which keeps NLP backends in the right basin
    around nonconvex constraints. Missing steps repeat the last input and
    hold the last state.
    """
    inputs = np.asarray(inputs)[:horizon]
    states = np.asarray(states)[: horizon + 1]
    if inputs.shape[0] < horizon:
        pad = horizon - inputs.shape[0]
        last_u = inputs[-1:] if inputs.shape[0] else np.zeros((1, inputs.shape[1]))
        inputs = np.vstack([inputs, np.repeat(last_u, pad, axis=0)])
        states = np.vstack([states, np.repeat(states[-1:], pad, axis=0)])
    return Solution(Status.OPTIMAL, 0.0, inputs, states, np.zeros(horizon), 0.0, 0, "guess",
                    "guess", states[0])


def _solve(solver, x: np.ndarray, label: str, failures: list[str],
           guess: Callable[[], Solution] | None = None) -> Solution | None:
    """Solve ``x``; ``guess`` builds an initial guess for solvers that use one."""
    if guess is not None and getattr(solver, "uses_initial_guess", False):
        guess_sol: Solution | None = guess()
    else:
        guess, guess_sol = None, None
    sol = solver.solve(x, warm_start=guess_sol, check=False)
    if not sol.success and guess is not None:
        sol = solver.solve(x, check=False)
    if not sol.success:
        failures.append(f"{label}: {sol.problem} {sol.status.value} at {np.round(x, 6).tolist()}")
        return None
    return sol


def decompose(mpc: HCMPC, x: np.ndarray, hc: Solution | None = None, with_c2: bool = True,
              with_lcss: bool = False, hc_next: Solution | None = None) -> PointwiseDecomposition:
    """Decompose at ``x`` (solving eq:VN_Ntilde there unless ``hc`` is given).

    Parameters
    ----------
    mpc : HCMPC
    x : array_like
    hc, hc_next : Solution, optional
        The HC solutions at ``x`` and ``x_{k+1}`` if already known (closed-loop
        runs keep them).
    with_c2 : bool
        Also evaluate ``V_{Ntilde-n}(x_d^*(n|x_s))`` along the optimiser of
        ``V_{Ntilde-1}(x_s)`` (the C2 ratio of Section VI-A).
    with_lcss : bool
        Also evaluate the tail values of the baseline's eq:ass1eq2LCSS.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    N, Nt = mpc.N, mpc.Ntilde
    failures: list[str] = []
    if hc is None:
        hc = mpc.solve(x)
    if hc_next is None:
        hc_next = _solve(mpc.solver, hc.states[1], "HC at x_{k+1}", failures,
                         lambda: _guess(hc.states[1:], hc.inputs[1:], N))
    s = N - Nt + 1
    x_s = hc.states[s]
    tail, short, full = mpc.tail(), mpc.uc(Nt - 1), mpc.uc(Nt)
    piece = (hc.states[s:], hc.inputs[s:])
    tail_s = _solve(tail, x_s, "V_Ntilde^Ntilde(x_s)", failures, lambda: _guess(*piece, Nt))
    short_s = _solve(short, x_s, "V_{Ntilde-1}(x_s)", failures, lambda: _guess(*piece, Nt - 1))
    uc_s = _solve(full, x_s, "V_Ntilde(x_s)", failures, lambda: _guess(*piece, Nt))
    tail_p = short_p = uc_p = None
    if hc_next is not None:
        p = N - Nt
        x_p = hc_next.states[p]
        piece = (hc_next.states[p:], hc_next.inputs[p:])
        tail_p = _solve(tail, x_p, "V_Ntilde^Ntilde(x_p)", failures, lambda: _guess(*piece, Nt))
        short_p = _solve(short, x_p, "V_{Ntilde-1}(x_p)", failures, lambda: _guess(*piece, Nt - 1))
        uc_p = _solve(full, x_p, "V_Ntilde(x_p)", failures, lambda: _guess(*piece, Nt))
    c2 = None
    if with_c2 and short_s is not None and uc_s is not None:
        c2 = np.empty(Nt)
        c2[0] = uc_s.value
        for n in range(1, Nt):
            sol = _solve(mpc.uc(Nt - n), short_s.states[n], f"V_{Nt - n}(x_d^*({n}|x_s))", failures,
                         partial(_guess, short_s.states[n:], short_s.inputs[n:], Nt - n))
            c2[n] = np.nan if sol is None else sol.value
    lcss = head = None
    if with_lcss:
        lcss = lcss_tail_values(mpc, hc, failures)
        tail_x = _solve(tail, x, "V_Ntilde^Ntilde(x_k)", failures)
        short_x = _solve(short, x, "V_{Ntilde-1}(x_k)", failures)
        if tail_x is not None and short_x is not None:
            head = (tail_x.value, short_x.value)
    return PointwiseDecomposition(N, Nt, x, hc, hc_next, tail_s, short_s, uc_s, tail_p, short_p,
                                  uc_p, c2, lcss, head, tuple(failures))


def lcss_tail_values(mpc: HCMPC, hc: Solution, failures: list[str]) -> np.ndarray:
    """``V_n^Ntilde(x_h^*(N-n|x_k))`` for ``n = Ntilde..N`` (reading of eq:ass1eq2LCSS).

    hcmpc's reading (see docs/reproduction.md): the tail of the HC optimiser
    from position ``N - n`` has ``n`` steps left with the same ``Ntilde - 1``
    states in the tail set, so it is compared with its own first stage cost.
    """
    N, Nt = mpc.N, mpc.Ntilde
    out = np.full(N - Nt + 1, np.nan)
    for i, n in enumerate(range(Nt, N + 1)):
        sol = _solve(mpc.hc(n, Nt), hc.states[N - n], f"V_{n}^Ntilde", failures,
                     partial(_guess, hc.states[N - n:], hc.inputs[N - n:], n))
        if sol is not None:
            out[i] = sol.value
    return out


# --- ratios ---------------------------------------------------------------------------------


def rdp(d: PointwiseDecomposition) -> Ratio | None:
    """``[V(x_k) - V(x_{k+1})] / lambda_0`` (eq:dyn_prog, eq:dyn_prog_2)."""
    if d.hc_next is None:
        return None
    return d.hc.value - d.hc_next.value, d.lambda0


def implicit_alpha(d: PointwiseDecomposition) -> Ratio | None:
    """``[V_Nt^Nt(x_s) - V_{Nt-1}(x_s)] / lambda_0`` (opt_alpha)."""
    if d.tail_s is None or d.short_s is None:
        return None
    return d.tail_s.value - d.short_s.value, d.lambda0


def implicit_omega(d: PointwiseDecomposition) -> Ratio | None:
    """``[V_Nt^Nt(x_p) - V_{Nt-1}(x_p)] / lambda_0`` (opt_omega)."""
    if d.tail_p is None or d.short_p is None:
        return None
    return d.tail_p.value - d.short_p.value, d.lambda0


def delta(d: PointwiseDecomposition) -> Ratio | None:
    """``[V_Nt^Nt(x_s) - V_Nt(x_s)] / V_Nt(x_s)`` (eq:VtildeVdiff1)."""
    if d.tail_s is None or d.uc_s is None:
        return None
    return d.tail_s.value - d.uc_s.value, d.uc_s.value


def kappa(d: PointwiseDecomposition) -> Ratio | None:
    """``lambda_0^+ / lambda_0`` (eq:kappa)."""
    if d.hc_next is None:
        return None
    return float(d.hc_next.stage_costs[0]), d.lambda0


def c1(n: int) -> Callable[[PointwiseDecomposition], Ratio | None]:
    """``lambda_n / lambda_0`` (eq:bctr; divided by ``sigma1^n`` later)."""

    def ratio(d: PointwiseDecomposition) -> Ratio | None:
        return float(d.lambdas[n]), d.lambda0

    return ratio


def c2(n: int) -> Callable[[PointwiseDecomposition], Ratio | None]:
    """``V_{Nt-n}(x_d^*(n|x_s)) / lambda_{N-Nt}`` with ``x_d^*`` the optimiser of ``V_{Nt-1}(x_s)``
    including its terminal state (eq:bunctr; divided by ``sum_{j=n}^{Nt-1} sigma2^{j+1}`` later)."""

    def ratio(d: PointwiseDecomposition) -> Ratio | None:
        if d.c2_values is None or not np.isfinite(d.c2_values[n]):
            return None
        return float(d.c2_values[n]), float(d.lambdas[d.N - d.Ntilde])

    return ratio


def c3(n: int) -> Callable[[PointwiseDecomposition], Ratio | None]:
    """``lambda_n^+ / lambda_0^+`` (eq:lctr; divided by ``sigma3^n`` later)."""

    def ratio(d: PointwiseDecomposition) -> Ratio | None:
        if d.hc_next is None:
            return None
        return float(d.hc_next.stage_costs[n]), float(d.hc_next.stage_costs[0])

    return ratio


def c4(n: int) -> Callable[[PointwiseDecomposition], Ratio | None]:
    """``l(x_d^*(n|x_p), u_d^*(n|x_p)) / lambda^+_{N-Nt}`` with ``x_d^*`` the optimiser of
    ``V_Nt(x_p)`` (eq:blctr; divided by ``sigma4^{n+1}`` later)."""

    def ratio(d: PointwiseDecomposition) -> Ratio | None:
        if d.uc_p is None or d.hc_next is None:
            return None
        return float(d.uc_p.stage_costs[n]), float(d.hc_next.stage_costs[d.N - d.Ntilde])

    return ratio


def lcss_eq1(d: PointwiseDecomposition) -> Ratio | None:
    """``V_Nt^Nt(x_k) / V_{Nt-1}(x_k)``: eq:ass1eq1LCSS in hcmpc's index mapping."""
    return d.lcss_head


def lcss_eq2(i: int) -> Callable[[PointwiseDecomposition], Ratio | None]:
    """``V_n^Nt(x_h^*(N-n|x_k)) / lambda_{N-n}`` for ``n = Nt + i`` (eq:ass1eq2LCSS)."""

    def ratio(d: PointwiseDecomposition) -> Ratio | None:
        if d.lcss_values is None or not np.isfinite(d.lcss_values[i]):
            return None
        n = d.Ntilde + i
        return float(d.lcss_values[i]), float(d.lambdas[d.N - n])

    return ratio
