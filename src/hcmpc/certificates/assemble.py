"""Assemble certificates, constants and bounds from the ratio extremes.

:func:`assemble` turns the extremes of the pointwise ratios (and, a
posteriori, the trajectory's decompositions) into every certificate of the
paper; :func:`bounds_at` evaluates the resulting bounds at one state.
"""

from __future__ import annotations

from typing import Any

from hcmpc.certificates import formulas
from hcmpc.certificates.aposteriori import trajectory_constants
from hcmpc.certificates.extremes import Extremes
from hcmpc.certificates.holdability import (
    holdability_delta,
    holdability_delta_along,
    quadratic_delta,
)
from hcmpc.certificates.result import (
    Certificate,
    alpha_certificate,
    not_applicable,
    omega_certificate,
)
from hcmpc.closed_loop import simulate


def _kw(ext_entry, method: str, eq: str, state_attr: str = "sup_state") -> dict[str, Any]:
    return {
        "worst_state": getattr(ext_entry, state_attr),
        "method": method,
        "n_states": ext_entry.n_states,
        "n_discarded": ext_entry.n_discarded,
        "equation": eq,
    }


def assemble(mpc, ext: Extremes, method, sig, delta_method, holdability_c, epsilon, notes, decs,
              threshold, discard, bridge, with_lcss):
    """Certificates and constants of one ``(N, Ntilde)`` from the ratio extremes ``ext``.

    ``decs`` (a posteriori only) are the trajectory's decompositions, from
    which the Section VI-B estimators read ``sigma1, C1, sigma2, delta``.
    """
    N, Nt = mpc.N, mpc.Ntilde
    certs: dict[str, Certificate] = {}
    # every standard constant is reported, None where it was not computed
    constants: dict[str, float | None] = dict.fromkeys(
        ("delta", "kappa", "C1", "C2", "C3", "C4", "sigma1", "sigma2", "sigma3", "sigma4", "c"))
    lemma_ok = N >= 3 and 2 <= Nt <= N - 1
    lemma_reason = (f"needs N >= 3 and 2 <= Ntilde <= N-1 (Lemmas 4 and 7); got (N, Ntilde) = "
                    f"({N}, {Nt}): for Ntilde = N the bound is an equality, use alpha_rdp")

    def ratio_or_reason(name: str) -> str:
        e = ext[name]
        if e.empty:
            return f"no usable state ({e.n_failed} failed solves, {e.n_discarded} discarded)"
        return ""

    # relaxed dynamic programming, checked directly (eq:dyn_prog, eq:dyn_prog_2)
    why = ratio_or_reason("rdp")
    if why:
        certs["alpha_rdp"] = not_applicable("alpha_rdp", why, "eq:dyn_prog", method)
        certs["omega_rdp"] = not_applicable("omega_rdp", why, "eq:dyn_prog_2", method)
    else:
        e = ext["rdp"]
        certs["alpha_rdp"] = alpha_certificate("alpha_rdp", e.inf, **_kw(e, method, "eq:dyn_prog", "inf_state"))
        certs["omega_rdp"] = omega_certificate("omega_rdp", 1.0 - e.sup, **_kw(e, method, "eq:dyn_prog_2"))
    # implicit (Lemma 3 opt_alpha, Lemma 5 opt_omega)
    for name, key, eq, fn in (("alpha_implicit", "implicit_alpha", "opt_alpha", None),
                              ("omega_implicit", "implicit_omega", "opt_omega", None)):
        why = "" if lemma_ok else lemma_reason
        why = why or ratio_or_reason(key)
        if why:
            certs[name] = not_applicable(name, why, eq, method)
            continue
        e = ext[key]
        if name == "alpha_implicit":
            certs[name] = alpha_certificate(name, 1.0 - e.sup, **_kw(e, method, eq))
        else:
            certs[name] = omega_certificate(name, e.inf, **_kw(e, method, eq, "inf_state"))
    # constants
    delta_direct = None if ext["delta"].empty else max(0.0, ext["delta"].sup)
    constants["delta"] = delta_direct
    constants["kappa"] = None if ext["kappa"].empty else ext["kappa"].inf
    # Theorem 1 / Theorem 2 constants
    C: dict[str, float] = {}
    constants_reason = ""
    if decs is not None:
        traj = trajectory_constants(decs, threshold, discard)
        constants.update(sigma1=traj.sigma1, sigma2=traj.sigma2, C1=traj.C1, C2=traj.C2)
        if traj.delta is not None:
            constants["delta"] = delta_direct = traj.delta
        constants["n_discarded_states"] = float(traj.n_discarded)
        if traj.reasons:
            notes.append(f"sigma2 not found at {len(traj.reasons)} states: {traj.reasons[0]}")
        if traj.C1 is not None and traj.sigma1 is not None and traj.sigma2 is not None and not traj.reasons:
            C = {"C1": traj.C1, "C2": 1.0}
            sigma12 = (traj.sigma1, traj.sigma2)
        else:
            sigma12 = None
        if sig is not None:
            constants.update(sigma3=sig[2], sigma4=sig[3])
            C3C4 = formulas.sigma_constants(_extreme_values(ext, N, Nt), N, Nt, (0.5, 0.5, sig[2], sig[3]))
            C.update(C3=C3C4["C3"], C4=C3C4["C4"])
            constants.update(C3=C["C3"], C4=C["C4"])
        sigma34 = None if sig is None else (sig[2], sig[3])
    else:
        if sig is not None:
            constants.update(sigma1=sig[0], sigma2=sig[1], sigma3=sig[2], sigma4=sig[3])
            families = [k for k in ext.ratios if k[:2] in ("c1", "c2", "c3", "c4")]
            missing = [k for k in families if ext[k].empty or ext[k].n_failed]
            if missing:
                constants_reason = (
                    f"ratios {', '.join(missing[:4])} could not be evaluated at every state (an "
                    "auxiliary problem is infeasible there, e.g. X2 not control invariant), so "
                    "Assumptions 3-4 cannot be verified")
                notes.append(constants_reason)
            else:
                C = formulas.sigma_constants(_extreme_values(ext, N, Nt), N, Nt, sig)
                constants.update(C)
        sigma12 = None if sig is None else (sig[0], sig[1])
        sigma34 = None if sig is None else (sig[2], sig[3])
    # delta by Proposition 4
    hold = None
    if delta_method == "holdability" or holdability_c is not None or epsilon is not None:
        if epsilon is None:
            notes.append("Proposition 4 needs epsilon (--epsilon); holdability delta skipped")
        else:
            try:
                if decs is not None:
                    found = holdability_delta_along(mpc, [d.x_s for d in decs], epsilon,
                                                    holdability_c, bridge, threshold)
                    if isinstance(found, str):
                        notes.append(f"Proposition 4 not applicable: {found}")
                    else:
                        hold = found
                else:
                    hold = holdability_delta(mpc, epsilon, c=holdability_c, bridge=bridge)
            except (TypeError, ValueError) as err:
                notes.append(f"Proposition 4 skipped: {err}")
            if hold is not None:
                constants.update(c=hold.c, delta_holdability=hold.delta, epsilon=epsilon)
                try:
                    constants["delta_quadratic"] = quadratic_delta(mpc, hold.c, epsilon)
                except TypeError as err:
                    notes.append(f"quadratic specialisation of Proposition 4 skipped: {err}")
    # Theorem 1 (eq:thm_alpha), eq:alp_red, Theorem 2 (eq:thm2)
    t1_reason = "" if lemma_ok else lemma_reason
    if not t1_reason and constants_reason:
        t1_reason = constants_reason
    if not t1_reason and (sigma12 is None or "C1" not in C):
        t1_reason = ("needs decay rates: pass sigma (s1,s2,s3,s4)" if decs is None else
                     "sigma1/sigma2 could not be estimated along the trajectory")
    delta_used = delta_direct if delta_method == "direct" else (None if hold is None else hold.delta)
    if t1_reason or delta_used is None:
        reason = t1_reason or "delta unavailable"
        certs["alpha_theorem1"] = not_applicable("alpha_theorem1", reason, "eq:thm_alpha", method)
        certs["alpha_reduced"] = not_applicable("alpha_reduced", reason, "eq:alp_red", method)
    else:
        s1, s2 = sigma12  # type: ignore[misc]
        used = {"C1": C["C1"], "C2": C["C2"], "sigma1": s1, "sigma2": s2, "delta": delta_used}
        value = formulas.theorem1_alpha(C["C1"], C["C2"], s1, s2, delta_used, N, Nt)
        certs["alpha_theorem1"] = alpha_certificate(
            "alpha_theorem1", value, constants=used, method=method, n_states=ext.n_states,
            equation="eq:thm_alpha", worst_state=None)
        if delta_direct is not None and delta_direct <= 1e-12:
            red = formulas.reduced_alpha(C["C1"], C["C2"], s1, s2, N, Nt)
            certs["alpha_reduced"] = alpha_certificate(
                "alpha_reduced", red, constants={k: v for k, v in used.items() if k != "delta"},
                method=method, n_states=ext.n_states, equation="eq:alp_red")
        else:
            certs["alpha_reduced"] = not_applicable(
                "alpha_reduced", f"V_Ntilde^Ntilde(x_s) > V_Ntilde(x_s) at some state (delta = "
                f"{delta_direct}); eq:alp_red needs x_d^*(1|x_s) in X1", "eq:alp_red", method)
        if hold is not None and delta_method == "direct":
            hv = formulas.theorem1_alpha(C["C1"], C["C2"], s1, s2, hold.delta, N, Nt)
            certs["alpha_theorem1_holdability"] = alpha_certificate(
                "alpha_theorem1_holdability", hv, constants={**used, "delta": hold.delta},
                method=method, n_states=ext.n_states, equation="eq:thm_alpha+eq:deltaeq")
        s_max = max(s1, s2)
        if 0 < s_max < 1 and C["C1"] * C["C2"] > 0:
            constants["stabilizing_horizon"] = float(
                formulas.stabilizing_horizon(C["C1"], C["C2"], s1, s2, delta_used))
    kappa = constants["kappa"]
    if not lemma_ok or sigma34 is None or "C3" not in C or kappa is None:
        reason = (lemma_reason if not lemma_ok else constants_reason
                  or "needs sigma3, sigma4 (pass sigma) and kappa")
        certs["omega_theorem2"] = not_applicable("omega_theorem2", reason, "eq:thm2", method)
    else:
        value = formulas.theorem2_omega(C["C3"], C["C4"], kappa, sigma34[0], sigma34[1], N, Nt)
        certs["omega_theorem2"] = omega_certificate(
            "omega_theorem2", value, equation="eq:thm2", method=method, n_states=ext.n_states,
            constants={"C3": C["C3"], "C4": C["C4"], "kappa": kappa, "sigma3": sigma34[0],
                       "sigma4": sigma34[1]})
    # baseline of the earlier constraint-horizon paper (eq:alpha_LCSS)
    if with_lcss:
        certs["alpha_lcss"] = _lcss(ext, N, Nt, method)
        constants["beta_lcss"] = certs["alpha_lcss"].constants.get("beta")
    # consistency: alpha <= 1 - omega for the same pair
    _consistency(certs, notes)
    return certs, constants


def _extreme_values(ext: Extremes, N: int, Nt: int) -> dict[str, float]:
    out = {}
    for name, e in ext.ratios.items():
        if name.startswith(("c1[", "c2[")):
            out[name] = e.sup
        elif name.startswith(("c3[", "c4[")):
            out[name] = e.inf
    return out


def _lcss(ext: Extremes, N: int, Nt: int, method: str) -> Certificate:
    keys = ["lcss_eq1"] + [f"lcss_eq2[{i}]" for i in range(N - Nt + 1)]
    if any(ext[k].empty for k in keys):
        return not_applicable("alpha_lcss", "baseline ratios unavailable", "eq:alpha_LCSS", method)
    beta = max(ext[k].sup for k in keys) - 1.0
    nt_lcss = Nt - 1
    if beta <= 0:
        return not_applicable("alpha_lcss", f"beta = {beta:.6g} <= 0 (eq:ass1eq1LCSS)",
                              "eq:alpha_LCSS", method)
    value = formulas.lcss_alpha(beta, N, nt_lcss)
    return alpha_certificate("alpha_lcss", value, constants={"beta": beta, "Ntilde_lcss": nt_lcss},
                             method=method, n_states=ext["lcss_eq1"].n_states,
                             equation="eq:alpha_LCSS")


def _consistency(certs: dict[str, Certificate], notes: list[str]) -> None:
    """Flag alpha > 1 - omega for one pair, and horizon-explicit alphas above the direct one."""
    direct = certs.get("alpha_rdp")
    for name in ("alpha_implicit", "alpha_theorem1", "alpha_reduced"):
        c = certs.get(name)
        if (c and direct and c.admissible and c.value is not None and direct.value is not None
                and c.value > direct.value + 1e-12):
            notes.append(f"inconsistent: {name} = {c.value:.9g} exceeds the direct RDP ratio "
                         f"alpha_rdp = {direct.value:.9g}; its constants do not hold at every "
                         "examined state")
    for a_name, o_name in (("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit"),
                           ("alpha_theorem1", "omega_theorem2")):
        a, o = certs.get(a_name), certs.get(o_name)
        if (a and o and a.admissible and o.admissible and a.value is not None
                and o.value is not None and a.value > 1.0 - o.value + 1e-9):
            notes.append(f"inconsistent constants: {a_name} = {a.value:.6g} > 1 - {o_name} = "
                         f"{1 - o.value:.6g} (at least one of them is not valid)")


def bounds_at(mpc, certs, x0, run, steps) -> dict[str, Any]:
    """``V(x0)`` and the upper/lower bounds every admissible certificate gives there."""
    if x0 is None:
        return {}
    V = mpc.solve(x0).value
    bounds: dict[str, Any] = {"value": V}
    uppers = {n: V / c.value for n in ("alpha_rdp", "alpha_implicit", "alpha_theorem1",
                                       "alpha_theorem1_holdability", "alpha_lcss")
              if (c := certs.get(n)) is not None and c.admissible}
    lowers = {n: V / (1.0 - c.value) for n in ("omega_rdp", "omega_implicit", "omega_theorem2")
              if (c := certs.get(n)) is not None and c.admissible}
    bounds["upper_by"] = uppers
    bounds["lower_by"] = lowers
    bounds["upper"] = min(uppers.values()) if uppers else None
    bounds["lower"] = max([V, *lowers.values()])
    if run is None and steps:
        run = simulate(mpc, x0, steps)
    if run is not None:
        bounds["closed_loop_cost"] = run.closed_loop_cost
        bounds["closed_loop_truncated"] = run.truncated
    return bounds
