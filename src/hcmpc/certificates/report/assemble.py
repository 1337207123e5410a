"""Certificates, constants and bounds of one ``(N, Ntilde)`` from its evidence.

:func:`assemble` calls one function of :mod:`~hcmpc.certificates.report.theorems` per
paper result; :func:`bounds_at` evaluates the certified (and the estimated)
bounds at ``x0``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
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
from hcmpc.certificates.options import CertifyOptions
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


def assemble(mpc: HCMPC, ev: Evidence, opts: CertifyOptions, decs: list | None,
             bridge: Callable | None = None) -> tuple[dict[str, Certificate],
                                                      dict[str, float | None], list[str]]:
    """Every certificate and constant of ``(N, Ntilde)`` from the evidence.

    ``decs`` (a posteriori only) are the trajectory's decompositions, from
    which the Section VI-B estimators read ``sigma1, C1, sigma2, delta``.
    """
    N, Nt, method = mpc.N, mpc.Ntilde, ev.method
    res = theorems.resolution(ev)
    certs: dict[str, Certificate] = {}
    notes: list[str] = []
    constants: dict[str, float | None] = dict.fromkeys(CONSTANT_NAMES)
    floor = omega_floor(mpc.problem)
    certs.update(theorems.rdp(ev, floor))
    certs.update(theorems.implicit(ev, N, Nt, floor))
    delta_direct, delta_why = _try(lambda: theorems.delta(ev))
    kappa, kappa_why = _try(lambda: theorems.kappa(ev))
    sigma: tuple[float, float, float, float] | None
    auto_why = ""
    if opts.sigma == "auto":
        sigma, auto_why = _auto_sigma(ev, N, Nt, delta_direct)
        if decs is None:
            notes.append(auto_why)
    else:
        sigma = opts.sigma  # type: ignore[assignment]  # a tuple or None once validated
    C: dict[str, Constant] = {}
    sigma12 = sigma34 = None
    c_why = ""
    if decs is not None:
        traj = trajectory_constants(decs, opts.threshold, opts.discard)
        constants["n_discarded_states"] = float(traj.n_discarded)
        if traj.delta is not None:
            delta_direct = Constant(traj.delta, traj.delta, True)
        if None not in (traj.C1, traj.sigma1, traj.sigma2) and not traj.reasons:
            C = {"C1": Constant(traj.C1, traj.C1, True), "C2": Constant(1.0, 1.0, True)}  # type: ignore[arg-type]
            sigma12 = (float(traj.sigma1), float(traj.sigma2))  # type: ignore[arg-type]
        else:
            c_why = "sigma1/sigma2 could not be estimated along the trajectory (see the sigma note)"
        if sigma is not None:
            lower, why = _try(lambda: theorems.decay_constants(ev, N, Nt, (0.5, 0.5, *sigma[2:])))
            if lower is not None:
                C.update(C3=lower["C3"], C4=lower["C4"])
                sigma34 = (sigma[2], sigma[3])
            else:
                c_why = c_why or why
        notes.append(_sigma_note(traj, sigma12, sigma, opts.sigma == "auto", auto_why))
    elif sigma is not None:
        found, c_why = _try(lambda: theorems.decay_constants(ev, N, Nt, sigma))
        if found is not None:
            C, sigma12, sigma34 = found, (sigma[0], sigma[1]), (sigma[2], sigma[3])
    else:
        c_why = "needs decay rates sigma = (s1, s2, s3, s4), each in (0, 1)"
    if sigma12 is not None:
        constants.update(sigma1=sigma12[0], sigma2=sigma12[1])
    if sigma34 is not None:
        constants.update(sigma3=sigma34[0], sigma4=sigma34[1])
    constants.update({k: v.value for k, v in C.items()})
    constants["delta"] = None if delta_direct is None else delta_direct.value
    constants["kappa"] = None if kappa is None else kappa.value

    hold, hold_why = _holdability(mpc, opts, decs, bridge)
    if hold_why:
        notes.append(hold_why)
    if hold is not None:
        constants.update(c=hold.c, delta_holdability=hold.delta, epsilon=opts.epsilon)
        try:
            constants["delta_quadratic"] = quadratic_delta(mpc, hold.c, opts.epsilon)  # type: ignore[arg-type]
        except TypeError as err:
            notes.append(f"quadratic specialisation of Proposition 4 skipped: {err}")

    def t1(delta_c: Constant | None, delta_reason: str, name: str, equation: str,
           how: str) -> Certificate:
        if "C1" not in C or sigma12 is None:
            return not_applicable(name, c_why, equation, method)
        if delta_c is None:
            return not_applicable(name, delta_reason or "delta unavailable", equation, method)
        try:
            return theorems.theorem1(N, Nt, C, sigma12, delta_c, how, name, equation,
                                     ev.statement if how == "estimate" else "", res)
        except NotApplicable as why:
            return not_applicable(name, str(why), equation, method)

    hold_c = None if hold is None else Constant(hold.delta, hold.delta, hold.method != "estimate")
    hold_method = method if hold is None or hold.method != "estimate" else "estimate"
    if opts.delta == "direct":
        certs["alpha_theorem1"] = t1(delta_direct, delta_why, "alpha_theorem1", "eq:thm_alpha",
                                     method)
        if hold is not None:
            certs["alpha_theorem1_holdability"] = t1(hold_c, hold_why,
                                                     "alpha_theorem1_holdability",
                                                     "eq:thm_alpha+eq:deltaeq", hold_method)
    else:
        certs["alpha_theorem1"] = t1(hold_c, hold_why or "Proposition 4 not computed",
                                     "alpha_theorem1", "eq:thm_alpha", hold_method)
    if "C1" in C and sigma12 is not None and delta_direct is not None:
        certs["alpha_reduced"] = theorems._guard(
            "alpha_reduced", "eq:alp_red", method,
            lambda: theorems.reduced(N, Nt, C, sigma12, delta_direct, method, ev.statement, res))
    else:
        certs["alpha_reduced"] = not_applicable("alpha_reduced", c_why or delta_why, "eq:alp_red",
                                                method)
    used_delta = delta_direct if opts.delta == "direct" else hold_c
    if "C1" in C and sigma12 is not None and used_delta is not None:
        s_max = max(sigma12)
        if 0 < s_max < 1 and C["C1"].value * C["C2"].value > 0:
            constants["stabilizing_horizon"] = float(closed_form.stabilizing_horizon(
                C["C1"].value, C["C2"].value, sigma12[0], sigma12[1], used_delta.value))
    if "C3" in C and sigma34 is not None and kappa is not None:
        certs["omega_theorem2"] = theorems._guard(
            "omega_theorem2", "eq:thm2", method,
            lambda: theorems.theorem2(N, Nt, C, sigma34, kappa, method, ev.statement))
    else:
        certs["omega_theorem2"] = not_applicable(
            "omega_theorem2", c_why or kappa_why or "needs sigma3, sigma4 and kappa", "eq:thm2",
            method)
    if opts.baseline:
        certs["alpha_lcss"] = theorems._guard("alpha_lcss", "eq:alpha_LCSS", method,
                                              lambda: theorems.lcss(ev, N, Nt))
        beta = certs["alpha_lcss"].constants.get("beta")
        constants["beta_lcss"] = beta
    notes += theorems.consistency(certs)
    return certs, constants, notes


def bounds_at(mpc: HCMPC, certs: dict[str, Certificate], x0: np.ndarray | None,
              run: ClosedLoopResult | None) -> dict[str, Any]:
    """``V(x0)``, the bounds of eq:clbd at ``x0`` and the simulated cost ``J`` of ``run``.

    ``upper``/``lower`` come from certified certificates only; the lower bound
    ``V/(1-omega)`` needs a certified ``alpha > 0`` for the same pair (Lemma 2).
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

    uppers = by(alphas, lambda a: V / a, "certified")
    lowers = by(omegas, lambda w: V / (1.0 - w), "certified") if uppers else {}
    bounds.update(upper_by=uppers, lower_by=lowers,
                  upper=min(uppers.values()) if uppers else None,
                  lower=max([V, *lowers.values()]))
    est_up = by(alphas, lambda a: V / a, "estimate")
    est_low = by(omegas, lambda w: V / (1.0 - w), "estimate") if (est_up or uppers) else {}
    if est_up or est_low:
        bounds.update(upper_estimate=min(est_up.values()) if est_up else None,
                      lower_estimate=max([V, *est_low.values()]))
    if run is not None:
        bounds["closed_loop_cost"] = run.closed_loop_cost if run.success else None
        bounds["closed_loop_truncated"] = run.truncated
        bounds["closed_loop_status"] = run.status
        bounds["closed_loop_steps"] = run.steps
    return bounds


#: why a certified omega alone bounds nothing (Lemma 2)
OMEGA_CAVEAT = ("the lower bound V/(1-omega) needs a certified alpha > 0 (Lemma 2) and none is "
                "certified, so the lower bound stays V")


def omega_caveats(certs: dict[str, Certificate]) -> dict[str, Certificate]:
    """Certified omegas with :data:`OMEGA_CAVEAT` when no alpha is certified (as :func:`bounds_at`)."""
    if any(c.status == "certified" for n, c in certs.items() if n.startswith("alpha")):
        return certs
    return {n: replace(c, caveat=OMEGA_CAVEAT) if n.startswith("omega") and c.status in
            ("certified", "estimate") else c for n, c in certs.items()}
