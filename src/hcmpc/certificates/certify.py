"""One entry point for every certificate: :func:`certify`.

A priori (uniform over ``X1``; exact for one-dimensional linear-quadratic
problems, sampled otherwise) or a posteriori (along the closed loop from
``x0``, any model). Returns a :class:`CertificationReport` whose
:meth:`~CertificationReport.to_dict` is the JSON of ``hcmpc certify``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc.certificates import decomposition as dec
from hcmpc.certificates import formulas
from hcmpc.certificates.aposteriori import trajectory_constants
from hcmpc.certificates.extremes import Extremes, exact_1d, over_points, sampled
from hcmpc.certificates.holdability import (
    holdability_delta,
    holdability_delta_along,
    quadratic_delta,
)
from hcmpc.certificates.result import (
    Certificate,
    _json_float,
    alpha_certificate,
    not_applicable,
    omega_certificate,
)
from hcmpc.closed_loop import ClosedLoopResult, simulate
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError
from hcmpc.sets.polyhedral import Box

CERTIFICATE_NAMES = (
    "alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_theorem1",
    "alpha_reduced", "alpha_theorem1_holdability", "omega_theorem2", "alpha_lcss",
)


@dataclass
class CertificationReport:
    """Every certificate, constant and bound for one ``(N, Ntilde)``."""

    N: int
    Ntilde: int
    mode: str
    method: str
    certificates: dict[str, Certificate]
    constants: dict[str, float | None]
    bounds: dict[str, Any]
    n_states: int
    notes: list[str] = field(default_factory=list)
    elapsed: float = 0.0
    #: the closed loop a posteriori certificates were read from (None a priori)
    closed_loop: ClosedLoopResult | None = field(default=None, repr=False)
    #: pointwise decompositions along that closed loop
    decompositions: list = field(default_factory=list, repr=False)
    extremes: Extremes | None = field(default=None, repr=False)

    def __getitem__(self, name: str) -> Certificate:
        return self.certificates[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "N": self.N,
            "Ntilde": self.Ntilde,
            "mode": self.mode,
            "method": self.method,
            "n_states": self.n_states,
            "certificates": {k: v.to_dict() for k, v in self.certificates.items()},
            "constants": {k: _json_float(v) for k, v in self.constants.items()},
            "bounds": {k: (v if isinstance(v, (bool, dict)) else _json_float(v))
                       for k, v in self.bounds.items()},
            "notes": self.notes,
            "elapsed_s": self.elapsed,
        }


def ratio_set(N: int, Nt: int, with_lcss: bool) -> dict[str, dec.RatioFn]:  # type: ignore[name-defined]
    ratios = {
        "rdp": dec.rdp,
        "implicit_alpha": dec.implicit_alpha,
        "implicit_omega": dec.implicit_omega,
        "delta": dec.delta,
        "kappa": dec.kappa,
    }
    for n in range(N - Nt + 1):
        ratios[f"c1[{n}]"] = dec.c1(n)
        ratios[f"c3[{n}]"] = dec.c3(n)
    for n in range(Nt):
        ratios[f"c2[{n}]"] = dec.c2(n)
        ratios[f"c4[{n}]"] = dec.c4(n)
    if with_lcss:
        ratios["lcss_eq1"] = dec.lcss_eq1
        for i in range(N - Nt + 1):
            ratios[f"lcss_eq2[{i}]"] = dec.lcss_eq2(i)
    return ratios


def _check_sigmas(sigmas) -> tuple[float, float, float, float] | None:
    if sigmas is None:
        return None
    values = tuple(float(s) for s in sigmas)
    if len(values) != 4:
        raise ConfigError("certify.sigma", f"expected four values s1,s2,s3,s4, got {len(values)}")
    for i, s in enumerate(values, start=1):
        if not (math.isfinite(s) and 0.0 < s < 1.0):
            raise ConfigError(f"certify.sigma{i}", f"decay rates must lie in (0, 1), got {s}")
    return values  # type: ignore[return-value]


def _kw(ext_entry, method: str, eq: str, state_attr: str = "sup_state") -> dict[str, Any]:
    return {
        "worst_state": getattr(ext_entry, state_attr),
        "method": method,
        "n_states": ext_entry.n_states,
        "n_discarded": ext_entry.n_discarded,
        "equation": eq,
    }


def certify(
    mpc: HCMPC,
    mode: str = "a-priori",
    x0=None,
    sigmas=None,
    delta_method: str = "direct",
    holdability_c: float | None = None,
    epsilon: float | None = None,
    threshold: float = 1e-5,
    steps: int = 200,
    method: str = "auto",
    samples: int = 256,
    discard: str = "term",
    bridge=None,
    with_lcss: bool = True,
    simulate_x0: bool = True,
    reuse: CertificationReport | None = None,
) -> CertificationReport:
    """Compute every certificate of the paper for ``mpc``'s ``(N, Ntilde)``.

    The auxiliary problems are solved by ``mpc``'s (auxiliary) backend, built
    once per horizon. For nonlinear models ``ipopt-compiled`` (IPOPT on
    compiled, disk-cached derivative kernels, tolerance 1e-10) is about 2.5x
    faster than ``ipopt`` on the quadrotor; ``fatrop`` converges only to 1e-6,
    too loosely for value-function differences, and ``rti`` is refused.

    Parameters
    ----------
    mpc : HCMPC
    mode : {"a-priori", "a-posteriori"}
    x0 : array_like, optional
        Bounds are reported at ``x0``; required a posteriori (the trajectory
        starts there).
    sigmas : (s1, s2, s3, s4), optional
        Decay rates for the a priori constants ``C1..C4`` (Section VI-A). A
        posteriori, ``sigma1, sigma2`` are estimated and ``s3, s4`` (if
        given) are used for Theorem 2.
    delta_method : {"direct", "holdability"}
        ``delta`` for Theorem 1: eq:VtildeVdiff1 or Proposition 4.
    holdability_c, epsilon : float, optional
        Local constant ``c`` (computed when omitted) and radius of eq:eps.
    threshold : float
        Denominators below it are discarded (and counted).
    steps : int
        Closed-loop steps (a posteriori, and for ``J`` at ``x0``).
    method : {"auto", "exact", "sampled"}
        A priori method; ``auto`` is exact for one-dimensional LQ problems.
    samples : int
        Sobol samples for the sampled method.
    discard : {"estimate", "term"}
        Reading of the denominator rule a posteriori (module
        :mod:`hcmpc.certificates.aposteriori`).
    bridge : callable, optional
        Holding bridge for Proposition 4 (default:
        :func:`~hcmpc.certificates.holdability.default_bridge`).
    reuse : CertificationReport, optional
        An a posteriori report of the same controller and ``x0``: its closed
        loop and decompositions are reused, so only the constants are
        recomputed (e.g. with another ``discard`` reading or ``sigmas``).
    """
    start = time.perf_counter()
    if mode not in ("a-priori", "a-posteriori"):
        raise ConfigError("certify.mode", f"expected 'a-priori' or 'a-posteriori', got {mode!r}")
    if delta_method not in ("direct", "holdability"):
        raise ConfigError("certify.delta", f"expected 'direct' or 'holdability', got {delta_method!r}")
    if not (math.isfinite(threshold) and threshold >= 0):
        raise ConfigError("certify.threshold", f"expected a finite value >= 0, got {threshold}")
    sig = _check_sigmas(sigmas)
    for label, solver in (("solver.backend", mpc.solver), ("solver.aux_backend", mpc.tail())):
        if getattr(solver, "is_approximate", False):
            raise ConfigError(label, f"certificates take differences of converged value functions; "
                              f"backend {solver.backend_name!r} returns approximate iterates. Use a "
                              "converged backend (daqp for QPs; ipopt or ipopt-compiled for NLPs)")
    N, Nt = mpc.N, mpc.Ntilde
    problem = mpc.problem
    notes: list[str] = []
    x0_arr = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if x0_arr is not None:
        if x0_arr.size != problem.nx:
            raise ConfigError("x0", f"expected {problem.nx} entries, got {x0_arr.size}")
        if mode == "a-priori" and not problem.X1.contains(x0_arr):
            raise ConfigError("x0", f"x0 = {x0_arr.tolist()} lies outside X1; the a priori "
                                    "certificates hold for states in X1 only")
    run = None
    if mode == "a-posteriori" and reuse is not None:
        if reuse.mode != mode or reuse.extremes is None or (reuse.N, reuse.Ntilde) != (N, Nt):
            raise ConfigError("certify.reuse", "reuse needs an a posteriori report of the same "
                                               "(N, Ntilde)")
        run, ext, decs, used = reuse.closed_loop, reuse.extremes, reuse.decompositions, "trajectory"
        if x0_arr is None or run is None or not np.allclose(run.states[0], x0_arr):
            raise ConfigError("certify.reuse", "the reused report starts from another x0")
    elif mode == "a-posteriori":
        if x0_arr is None:
            raise ConfigError("x0", "a posteriori certification needs x0 (the trajectory start)")
        run = simulate(mpc, x0_arr, steps, keep_solutions=True)
        if not run.success:
            notes.append(f"closed loop stopped early: {run.message}")
        last = run.converged_step if run.converged_step is not None else run.steps
        states = run.states[: min(last, len(run.solutions))]
        ext, decs = over_points(mpc, states, ratio_set(N, Nt, with_lcss), threshold,
                                method="trajectory", with_lcss=with_lcss,
                                hc_solutions=run.solutions[: len(states)])
        used = "trajectory"
    else:
        one_d = problem.nx == 1 and isinstance(problem.X1, Box) and problem.hc().is_linear_quadratic
        if method == "exact" and not one_d:
            raise ConfigError("certify.method", "the exact method needs a one-dimensional LQ problem "
                                                "with a box X1; use 'sampled'")
        if method == "auto":
            method = "exact" if one_d else "sampled"
        if method == "exact":
            ext = exact_1d(mpc, ratio_set(N, Nt, with_lcss), threshold=0.0, with_lcss=with_lcss)
        elif method == "sampled":
            ext = sampled(mpc, ratio_set(N, Nt, with_lcss), n_samples=samples, threshold=threshold,
                          refine=("rdp", "implicit_alpha", "implicit_omega", "delta"),
                          with_lcss=with_lcss)
        else:
            raise ConfigError("certify.method", f"expected auto, exact or sampled, got {method!r}")
        decs = []
        used = method
    certs, constants = _assemble(mpc, ext, used, sig, delta_method, holdability_c, epsilon, notes,
                                 decs if mode == "a-posteriori" else None, threshold, discard, bridge,
                                 with_lcss)
    bounds = _bounds(mpc, certs, constants, x0_arr, run, steps if simulate_x0 else 0)
    if ext.failures:
        notes.append(f"{len(ext.failures)} auxiliary solves failed, e.g. {ext.failures[0]}")
    return CertificationReport(N, Nt, mode, used, certs, constants, bounds, ext.n_states, notes,
                               time.perf_counter() - start, run, decs, ext)


def _assemble(mpc, ext: Extremes, method, sig, delta_method, holdability_c, epsilon, notes, decs,
              threshold, discard, bridge, with_lcss):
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
        if (c and direct and c.admissible and direct.value is not None
                and c.value > direct.value + 1e-12):
            notes.append(f"inconsistent: {name} = {c.value:.9g} exceeds the direct RDP ratio "
                         f"alpha_rdp = {direct.value:.9g}; its constants do not hold at every "
                         "examined state")
    for a_name, o_name in (("alpha_rdp", "omega_rdp"), ("alpha_implicit", "omega_implicit"),
                           ("alpha_theorem1", "omega_theorem2")):
        a, o = certs.get(a_name), certs.get(o_name)
        if a and o and a.admissible and o.admissible and a.value > 1.0 - o.value + 1e-9:
            notes.append(f"inconsistent constants: {a_name} = {a.value:.6g} > 1 - {o_name} = "
                         f"{1 - o.value:.6g} (at least one of them is not valid)")


def _bounds(mpc, certs, constants, x0, run, steps) -> dict[str, Any]:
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
