"""Certificates, constants and bounds of one ``(N, Ntilde)`` from its evidence.

:func:`assemble` calls one function of :mod:`~hcmpc.certificates.report.theorems` per
paper result; :func:`bounds_at` evaluates the certified (and the estimated)
bounds at ``x0``.
"""

from __future__ import annotations

import math

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hcmpc.certificates.evidence.aposteriori import trajectory_constants
from hcmpc.certificates.evidence.evidence import Evidence
from hcmpc.certificates.evidence.holdability import (
    HoldabilityResult,
    holdability_delta,
    holdability_delta_along,
    quadratic_delta,
)
from hcmpc.certificates.formulas import closed_form, decay
from hcmpc.certificates.formulas.conditions import NotApplicable
from hcmpc.certificates.formulas.structural import omega_floor
from hcmpc.settings.certify import CertifyOptions
from hcmpc.certificates.report import theorems
from hcmpc.certificates.report.report import Certificate, not_applicable
from hcmpc.certificates.report.theorems import Constant
from hcmpc.closed_loop import ClosedLoopResult
from hcmpc.controller import HCMPC

CONSTANT_NAMES = ("delta", "kappa", "C1", "C2", "C3", "C4", "sigma1", "sigma2", "sigma3",
                  "sigma4", "c")


def _try(fn: Callable[[], Any]) -> tuple[Any, str]:
    try:
        return fn(), ""
    except NotApplicable as why:
        return None, str(why)


def _auto_sigma(ev: Evidence, N: int, Nt: int,
                delta_c: Constant | None) -> tuple[tuple[float, float, float, float] | None, str]:
    """``sigma = "auto"``: rates from the sigma-free extremes (:func:`decay.choose`)."""
    want = ([(f"c1[{n}]", "sup") for n in range(N - Nt + 1)]
            + [(f"c2[{n}]", "sup") for n in range(Nt)]
            + [(f"c3[{n}]", "inf") for n in range(N - Nt + 1)]
            + [(f"c4[{n}]", "inf") for n in range(Nt)])
    try:
        extremes = {name: theorems.side(ev, name, d).value for name, d in want}
    except NotApplicable as why:
        return None, f"sigma = auto: the decay rates could not be chosen ({why})"
    choice = decay.choose(extremes, N, Nt, 0.0 if delta_c is None else delta_c.value)
    chosen = tuple(round(s, 6) for s in choice.sigma)
    return choice.sigma, f"sigma = auto chose {chosen}: {choice.reason}"


def _sigma_note(traj: Any, sigma12: tuple[float, float] | None, sigma: tuple | None,
                auto: bool, auto_why: str) -> str:
    """The one note on the decay rates a posteriori: which were estimated, which given."""
    if sigma12 is not None:
        first = (f"sigma1, sigma2 = ({sigma12[0]:.6g}, {sigma12[1]:.6g}), estimated along the "
                 "trajectory (Section VI-B)")
    elif traj.reasons:
        first = (f"sigma1, sigma2 could not be estimated along the trajectory: sigma2 not found "
                 f"at {len(traj.reasons)} states, e.g. {traj.reasons[0]}")
    else:
        first = "sigma1, sigma2 could not be estimated along the trajectory (no admissible C1)"
    if sigma is None:
        rest = (auto_why if auto else
                "sigma3, sigma4 not given: Theorem 2 needs them (--sigma s1,s2,s3,s4 or auto)")
    else:
        how = "chosen by sigma = auto" if auto else "as given"
        rest = f"sigma3, sigma4 = ({sigma[2]:.6g}, {sigma[3]:.6g}), {how}"
        if not auto and sigma12 is not None and (sigma[0], sigma[1]) != sigma12:
            rest += f" (the given sigma1, sigma2 = ({sigma[0]:g}, {sigma[1]:g}) are not used)"
    return f"a posteriori decay rates: {first}; {rest}"


def _holdability(mpc: HCMPC, opts: CertifyOptions, decs: list | None,
                 bridge: Callable | None) -> tuple[HoldabilityResult | None, str]:
    """Proposition 4's delta (eq:deltaeq), or the reason it is not computed."""
    if opts.epsilon is None:
        if opts.delta == "holdability" or opts.holdability_c is not None:
            return None, "Proposition 4 needs epsilon (the radius of eq:eps)"
        return None, ""
    try:
        if decs is not None:
            return holdability_delta_along(mpc, [d.x_s for d in decs], opts.epsilon,
                                           opts.holdability_c, bridge, opts.threshold), ""
        return holdability_delta(mpc, opts.epsilon, c=opts.holdability_c, bridge=bridge,
                                 n_samples=opts.samples, seed=opts.seed), ""
    except (NotApplicable, TypeError) as why:
        return None, f"Proposition 4 not applicable: {why}"


@dataclass
class _Decay:
    """The decay constants ``C1..C4`` the theorems read, their rates, and why any is missing."""

    C: dict[str, Constant] = field(default_factory=dict)
    sigma12: tuple[float, float] | None = None
    sigma34: tuple[float, float] | None = None
    why: str = ""

    @property
    def upper(self) -> bool:
        """``C1, C2`` and ``sigma1, sigma2`` are known (Theorem 1, eq:alp_red)."""
        return "C1" in self.C and self.sigma12 is not None

    @property
    def lower(self) -> bool:
        """``C3, C4`` and ``sigma3, sigma4`` are known (Theorem 2)."""
        return "C3" in self.C and self.sigma34 is not None


def _rates(ev: Evidence, opts: CertifyOptions, N: int, Nt: int,
           delta_c: Constant | None) -> tuple[tuple[float, float, float, float] | None, str]:
    """The decay rates: as given, or chosen by ``sigma = "auto"`` (with its note)."""
    if opts.sigma == "auto":
        return _auto_sigma(ev, N, Nt, delta_c)
    return opts.sigma, ""  # type: ignore[return-value]  # a tuple or None once validated


def _a_priori(ev: Evidence, N: int, Nt: int,
              sigma: tuple[float, float, float, float] | None) -> _Decay:
    """Section VI-A: ``C1..C4`` over ``X1`` for the given rates."""
    if sigma is None:
        return _Decay(why="needs decay rates sigma = (s1, s2, s3, s4), each in (0, 1)")
    found, why = _try(lambda: theorems.decay_constants(ev, N, Nt, sigma))
    if found is None:
        return _Decay(why=why)
    return _Decay(found, (sigma[0], sigma[1]), (sigma[2], sigma[3]))


def _a_posteriori(ev: Evidence, N: int, Nt: int, decs: list, opts: CertifyOptions,
                  sigma: tuple[float, float, float, float] | None, auto_why: str,
                  constants: dict[str, float | None],
                  notes: list[str]) -> tuple[_Decay, Constant | None]:
    """Section VI-B: ``C1, sigma1, sigma2, delta`` along the trajectory; ``C3, C4`` from ``ev``.

    Returns the constants and the trajectory's ``delta`` (None: not estimated); records the
    number of discarded states and appends the note on the decay rates.
    """
    traj = trajectory_constants(decs, opts.threshold, opts.discard)
    constants["n_discarded_states"] = float(traj.n_discarded)
    delta = None if traj.delta is None else Constant(traj.delta, traj.delta, True)
    decay = _Decay()
    if None not in (traj.C1, traj.sigma1, traj.sigma2) and not traj.reasons:
        decay.C = {"C1": Constant(traj.C1, traj.C1, True), "C2": Constant(1.0, 1.0, True)}  # type: ignore[arg-type]
        decay.sigma12 = (float(traj.sigma1), float(traj.sigma2))  # type: ignore[arg-type]
    else:
        decay.why = "sigma1/sigma2 could not be estimated along the trajectory (see the sigma note)"
    if sigma is not None:
        lower, why = _try(lambda: theorems.decay_constants(ev, N, Nt, (0.5, 0.5, *sigma[2:])))
        if lower is not None:
            decay.C.update(C3=lower["C3"], C4=lower["C4"])
            decay.sigma34 = (sigma[2], sigma[3])
        else:
            decay.why = decay.why or why
    notes.append(_sigma_note(traj, decay.sigma12, sigma, opts.sigma == "auto", auto_why))
    return decay, delta


def _record(constants: dict[str, float | None], decay: _Decay, delta: Constant | None,
            kappa: Constant | None) -> None:
    """The rates, ``C1..C4``, ``delta`` and ``kappa`` into the report's constants."""
    if decay.sigma12 is not None:
        constants.update(sigma1=decay.sigma12[0], sigma2=decay.sigma12[1])
    if decay.sigma34 is not None:
        constants.update(sigma3=decay.sigma34[0], sigma4=decay.sigma34[1])
    constants.update({k: v.value for k, v in decay.C.items()})
    constants["delta"] = None if delta is None else delta.value
    constants["kappa"] = None if kappa is None else kappa.value


def _proposition4(mpc: HCMPC, opts: CertifyOptions, decs: list | None, bridge: Callable | None,
                  constants: dict[str, float | None],
                  notes: list[str]) -> tuple[HoldabilityResult | None, str]:
    """Proposition 4's delta with its constants and notes, or the reason it is not computed."""
    hold, hold_why = _holdability(mpc, opts, decs, bridge)
    if hold_why:
        notes.append(hold_why)
    if hold is not None:
        constants.update(c=hold.c, delta_holdability=hold.delta, epsilon=opts.epsilon)
        try:
            constants["delta_quadratic"] = quadratic_delta(mpc, hold.c, opts.epsilon)  # type: ignore[arg-type]
        except TypeError as err:
            notes.append(f"quadratic specialisation of Proposition 4 skipped: {err}")
    return hold, hold_why


def _theorem1(ev: Evidence, N: int, Nt: int, decay: _Decay, delta_c: Constant | None,
              delta_reason: str, name: str, equation: str, how: str) -> Certificate:
    """One Theorem 1 alpha for one delta (``how``: the method it is labelled with)."""
    if not decay.upper:
        return not_applicable(name, decay.why, equation, ev.method)
    if delta_c is None:
        return not_applicable(name, delta_reason or "delta unavailable", equation, ev.method)
    try:
        return theorems.theorem1(N, Nt, decay.C, decay.sigma12, delta_c, how, name,  # type: ignore[arg-type]
                                 equation, ev.statement if how == "estimate" else "",
                                 theorems.resolution(ev))
    except NotApplicable as why:
        return not_applicable(name, str(why), equation, ev.method)


def _upper(ev: Evidence, N: int, Nt: int, opts: CertifyOptions, decay: _Decay,
           direct: tuple[Constant | None, str], hold: tuple[Constant | None, str, str]
           ) -> dict[str, Certificate]:
    """Theorem 1's alphas (with the direct and/or Proposition 4's delta) and eq:alp_red.

    ``direct`` is the direct delta and why it is missing; ``hold`` Proposition 4's, why it
    is missing and the method it rests on.
    """
    (delta_direct, delta_why), (hold_c, hold_why, hold_method) = direct, hold
    certs: dict[str, Certificate] = {}
    if opts.delta == "direct":
        certs["alpha_theorem1"] = _theorem1(ev, N, Nt, decay, delta_direct, delta_why,
                                            "alpha_theorem1", "eq:thm_alpha", ev.method)
        if hold_c is not None:
            certs["alpha_theorem1_holdability"] = _theorem1(
                ev, N, Nt, decay, hold_c, hold_why, "alpha_theorem1_holdability",
                "eq:thm_alpha+eq:deltaeq", hold_method)
    else:
        certs["alpha_theorem1"] = _theorem1(ev, N, Nt, decay, hold_c,
                                            hold_why or "Proposition 4 not computed",
                                            "alpha_theorem1", "eq:thm_alpha", hold_method)
    if decay.upper and delta_direct is not None:
        certs["alpha_reduced"] = theorems._guard(
            "alpha_reduced", "eq:alp_red", ev.method,
            lambda: theorems.reduced(N, Nt, decay.C, decay.sigma12, delta_direct,  # type: ignore[arg-type]
                                     ev.method, ev.statement, theorems.resolution(ev)))
    else:
        certs["alpha_reduced"] = not_applicable("alpha_reduced", decay.why or delta_why,
                                                "eq:alp_red", ev.method)
    return certs


def _stabilizing_horizon(decay: _Decay, delta: Constant | None) -> float | None:
    """Proposition 5's horizon for the delta Theorem 1 used (None: not computable)."""
    if not decay.upper or delta is None:
        return None
    C1, C2 = decay.C["C1"].value, decay.C["C2"].value
    s1, s2 = decay.sigma12  # type: ignore[misc]
    finite = all(map(math.isfinite, (C1, C2, delta.value)))
    if 0 < max(s1, s2) < 1 and C1 > 0 and C2 > 0 and finite:
        return float(closed_form.stabilizing_horizon(C1, C2, s1, s2, delta.value))
    return None  # (an overflowed constant, e.g. C of sigma = 1e-30: not computable)


def _theorem2(ev: Evidence, N: int, Nt: int, decay: _Decay, kappa: Constant | None,
              kappa_why: str) -> Certificate:
    """Theorem 2's omega, or why it does not apply."""
    if decay.lower and kappa is not None:
        return theorems._guard(
            "omega_theorem2", "eq:thm2", ev.method,
            lambda: theorems.theorem2(N, Nt, decay.C, decay.sigma34, kappa,  # type: ignore[arg-type]
                                      ev.method, ev.statement))
    return not_applicable("omega_theorem2",
                          decay.why or kappa_why or "needs sigma3, sigma4 and kappa", "eq:thm2",
                          ev.method)


def assemble(mpc: HCMPC, ev: Evidence, opts: CertifyOptions, decs: list | None,
             bridge: Callable | None = None) -> tuple[dict[str, Certificate],
                                                      dict[str, float | None], list[str]]:
    """Every certificate and constant of ``(N, Ntilde)`` from the evidence.

    ``decs`` (a posteriori only) are the trajectory's decompositions, from
    which the Section VI-B estimators read ``sigma1, C1, sigma2, delta``.
    """
    N, Nt = mpc.N, mpc.Ntilde
    notes: list[str] = []
    constants: dict[str, float | None] = dict.fromkeys(CONSTANT_NAMES)
    floor = omega_floor(mpc.problem)
    certs = {**theorems.rdp(ev, floor), **theorems.implicit(ev, N, Nt, floor)}
    delta_direct, delta_why = _try(lambda: theorems.delta(ev))
    kappa, kappa_why = _try(lambda: theorems.kappa(ev))
    sigma, auto_why = _rates(ev, opts, N, Nt, delta_direct)
    if decs is None:
        if opts.sigma == "auto":
            notes.append(auto_why)
        decay = _a_priori(ev, N, Nt, sigma)
    else:
        decay, delta_traj = _a_posteriori(ev, N, Nt, decs, opts, sigma, auto_why, constants,
                                          notes)
        if delta_traj is not None:
            delta_direct = delta_traj
    _record(constants, decay, delta_direct, kappa)
    hold, hold_why = _proposition4(mpc, opts, decs, bridge, constants, notes)
    hold_c = None if hold is None else Constant(hold.delta, hold.delta, hold.method != "estimate")
    hold_method = ev.method if hold is None or hold.method != "estimate" else "estimate"
    certs.update(_upper(ev, N, Nt, opts, decay, (delta_direct, delta_why),
                        (hold_c, hold_why, hold_method)))
    horizon = _stabilizing_horizon(decay, delta_direct if opts.delta == "direct" else hold_c)
    if horizon is not None:
        constants["stabilizing_horizon"] = horizon
    certs["omega_theorem2"] = _theorem2(ev, N, Nt, decay, kappa, kappa_why)
    if opts.baseline:
        certs["alpha_lcss"] = theorems._guard("alpha_lcss", "eq:alpha_LCSS", ev.method,
                                              lambda: theorems.lcss(ev, N, Nt))
        constants["beta_lcss"] = certs["alpha_lcss"].constants.get("beta")
    notes += theorems.consistency(certs)
    return certs, constants, notes


def bounds_at(mpc: HCMPC, certs: dict[str, Certificate], x0: np.ndarray | None,
              run: ClosedLoopResult | None) -> dict[str, Any]:
    """``V(x0)``, the bounds of eq:clbd at ``x0`` and the simulated cost ``J`` of ``run``.

    ``upper``/``lower`` come from certified certificates only; the lower bound
    ``V/(1-omega)`` needs a certified ``alpha > 0`` for the same pair (Lemma 2). ``V``
    itself is a lower bound only where ``omega >= 0`` holds by construction
    (:func:`~hcmpc.certificates.formulas.structural.omega_floor`); elsewhere ``lower`` is
    None unless a certified omega gives one.
    ``upper_estimate``/``lower_estimate`` are the same bounds from estimates.
    """
    if x0 is None:
        return {}
    V = mpc.solve(x0).value
    bounds: dict[str, Any] = {"value": V}
    alphas = ("alpha_rdp", "alpha_implicit", "alpha_theorem1", "alpha_theorem1_holdability",
              "alpha_lcss")
    omegas = ("omega_rdp", "omega_implicit", "omega_theorem2")

    def by(names: tuple[str, ...], fn: Callable[[float], float], status: str) -> dict[str, float]:
        return {n: fn(c.value) for n in names
                if (c := certs.get(n)) is not None and c.status == status and c.value is not None}

    # V itself bounds J from below only where omega >= 0 holds by construction (the floor)
    floor = [V] if omega_floor(mpc.problem) else []
    uppers = by(alphas, lambda a: V / a, "certified")
    lowers = by(omegas, lambda w: V / (1.0 - w), "certified") if uppers else {}
    bounds.update(upper_by=uppers, lower_by=lowers,
                  upper=min(uppers.values()) if uppers else None,
                  lower=max([*floor, *lowers.values()], default=None))
    est_up = by(alphas, lambda a: V / a, "estimate")
    est_low = by(omegas, lambda w: V / (1.0 - w), "estimate") if (est_up or uppers) else {}
    if est_up or est_low:
        bounds.update(upper_estimate=min(est_up.values()) if est_up else None,
                      lower_estimate=max([*floor, *est_low.values()], default=None))
    if run is not None:
        bounds["closed_loop_cost"] = run.closed_loop_cost if run.success else None
        bounds["closed_loop_truncated"] = run.truncated
        bounds["closed_loop_status"] = run.status
        bounds["closed_loop_steps"] = run.steps
    return bounds


#: why a certified omega alone bounds nothing (Lemma 2)
OMEGA_CAVEAT = ("the lower bound V/(1-omega) needs a certified alpha > 0 (Lemma 2) and none is "
                "certified, so it adds nothing to the lower bound")


def omega_caveats(certs: dict[str, Certificate]) -> dict[str, Certificate]:
    """Certified omegas with :data:`OMEGA_CAVEAT` when no alpha is certified (as :func:`bounds_at`)."""
    if any(c.status == "certified" for n, c in certs.items() if n.startswith("alpha")):
        return certs
    return {n: replace(c, caveat=OMEGA_CAVEAT) if n.startswith("omega") and c.status in
            ("certified", "estimate") else c for n, c in certs.items()}
