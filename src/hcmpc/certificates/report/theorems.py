"""Each paper result as a small function of already computed extremes and constants.

The functions read :class:`~hcmpc.certificates.evidence.evidence.Evidence` (the
extremes of the pointwise ratios) and return
:class:`~hcmpc.certificates.report.report.Certificate` objects; a result that does
not apply raises :class:`~hcmpc.certificates.formulas.conditions.NotApplicable`. Safe sides
are combined into ``value`` (for global evidence a proven bound), the
attained sides into ``witness_value``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hcmpc.certificates.evidence.evidence import Evidence, Side
from hcmpc.certificates.formulas.closed_form import (
    lcss_alpha,
    reduced_alpha,
    sigma_constants,
    theorem1_alpha,
    theorem2_omega,
)
from hcmpc.certificates.formulas.conditions import NotApplicable, lemma_horizons
from hcmpc.certificates.report.report import (
    ALPHA_TOL,
    Certificate,
    alpha_certificate,
    not_applicable,
    omega_certificate,
)


#: eq:alp_red needs delta = 0; a proven bound of delta this small, attained 0, is 0 within the
#: round-off of the forms (the global method's bound carries that round-off in ratio units,
#: :func:`~hcmpc.certificates.bounds.bernstein.margin`, so it is not exactly 0)
DELTA_ZERO = 1e-9


def side(ev: Evidence, ratio: str, direction: str, unbounded: bool = False) -> Side:
    """The evidence's side of ``ratio``; NotApplicable (with why) when it is unavailable.

    With ``unbounded`` a side with a witness but no finite bound (a budget that ran out on
    an unbounded branch) is returned too: an omega floored by construction needs only the
    witness (:func:`_floored`).
    """
    entry = ev[ratio]
    s = entry.side(direction)
    if entry.n_failed:
        raise NotApplicable(f"auxiliary solves failed at {entry.n_failed} of the examined states "
                            f"for {ratio} (an assumption is broken there, e.g. X1 not control "
                            f"invariant){': ' + ev.failures[0] if ev.failures else ''}")
    if unbounded and not s.proven and np.isinf(s.value) and np.isfinite(s.witness_value):
        return s
    if not s.available:
        where = ("" if s.witness_state is None or "x = " in s.reason else
                 f" (at x = {np.round(s.witness_state, 9).tolist()})")
        raise NotApplicable((s.reason + where) if s.reason else
                            f"no usable state for {ratio} ({entry.n_discarded} discarded)")
    return s


def _proven(ev: Evidence, *sides_: Side) -> bool:
    if ev.method in ("exact", "global"):
        return all(s.proven for s in sides_)
    return ev.method == "trajectory"


def _statement(ev: Evidence, ratio: str) -> str:
    """What the value rests on: the evidence's own statement, or what a trajectory checked."""
    entry = ev[ratio]
    if ev.method != "trajectory":
        return ev.statement
    text = f"checked at the {entry.n_states} states of the closed loop from x0 (not uniform over X1)"
    if entry.n_discarded:
        text += (f"; {entry.n_discarded} states whose denominator is below the threshold were not "
                 "checked")
    return text


def resolution(ev: Evidence) -> float:
    """Below this an alpha is zero within the evidence's accuracy."""
    return max(ALPHA_TOL, ev.tolerance)


def _common(ev: Evidence, s: Side, ratio: str, equation: str) -> dict[str, Any]:
    entry = ev[ratio]
    return {"witness_state": s.witness_state, "n_states": entry.n_states,
            "n_discarded": entry.n_discarded, "equation": equation,
            "statement": _statement(ev, ratio), "gap": s.gap if ev.method == "global" else 0.0}


def _guard(name: str, equation: str, method: str, make) -> Certificate:
    try:
        return make()
    except NotApplicable as why:
        return not_applicable(name, str(why), equation, method)


def _floored(ev: Evidence, s: Side, value: float, witness: float, floor: str, name: str,
             ratio: str, equation: str) -> Certificate:
    """An omega certificate, raised to its structural bound 0 where the evidence proves less.

    ``floor`` is the argument that ``omega >= 0`` at every state (empty: none). With it, a
    proven side below 0, or a side the evidence did not prove (a gap not closed, a budget
    run out), is certified as 0: the bound rests on the problems' definitions and the
    assumptions checked for every a priori certificate, not on the evidence. An attained
    ``witness`` below 0 by more than the evidence's resolution contradicts the argument (a
    broken assumption or a numerical error): then nothing is raised. Estimates stay estimates.
    """
    common = _common(ev, s, ratio, equation)
    proven = _proven(ev, s)
    contradicted = witness < -resolution(ev)
    if not floor or contradicted or ev.method == "estimate" or (proven and value >= 0.0):
        return omega_certificate(name, value, method=ev.method, proven=proven,
                                 witness_value=witness, **common)
    if ev.method == "global":
        common["gap"] = abs(witness) if np.isfinite(witness) else None
    cert = omega_certificate(name, 0.0, method=ev.method, proven=True, witness_value=witness,
                             **common)
    evidence = (f"the evidence alone proves {value:.3g}" if proven else
                f"the evidence's bound {value:.3g} is not proven ({s.reason or 'see the evidence'})")
    return replace(cert, reason=f"omega >= 0 holds by construction: {floor}; {evidence} "
                                f"(attained {witness:.3g})")


def rdp(ev: Evidence, floor: str = "") -> dict[str, Certificate]:
    """Relaxed dynamic programming checked directly: eq:dyn_prog (alpha) and eq:dyn_prog_2 (omega).

    ``floor`` (:func:`~hcmpc.certificates.formulas.structural.omega_floor`) is the argument that
    ``omega >= 0`` holds by construction, or ``""``.
    """
    def alpha() -> Certificate:
        s = side(ev, "rdp", "inf")
        return alpha_certificate("alpha_rdp", s.value, method=ev.method, proven=_proven(ev, s),
                                 resolution=resolution(ev), witness_value=s.witness_value,
                                 **_common(ev, s, "rdp", "eq:dyn_prog"))

    def omega() -> Certificate:
        s = side(ev, "rdp", "sup", unbounded=bool(floor))
        return _floored(ev, s, 1.0 - s.value, 1.0 - s.witness_value, floor, "omega_rdp",
                        "rdp", "eq:dyn_prog_2")

    return {"alpha_rdp": _guard("alpha_rdp", "eq:dyn_prog", ev.method, alpha),
            "omega_rdp": _guard("omega_rdp", "eq:dyn_prog_2", ev.method, omega)}


def implicit(ev: Evidence, N: int, Nt: int, floor: str = "") -> dict[str, Certificate]:
    """Lemma 3 (opt_alpha) and Lemma 5 (opt_omega); ``floor`` as in :func:`rdp`."""
    def alpha() -> Certificate:
        lemma_horizons(N, Nt)
        s = side(ev, "implicit_alpha", "sup")
        return alpha_certificate("alpha_implicit", 1.0 - s.value, method=ev.method,
                                 proven=_proven(ev, s), resolution=resolution(ev),
                                 witness_value=1.0 - s.witness_value,
                                 **_common(ev, s, "implicit_alpha", "opt_alpha"))

    def omega() -> Certificate:
        lemma_horizons(N, Nt)
        s = side(ev, "implicit_omega", "inf", unbounded=bool(floor))
        return _floored(ev, s, s.value, s.witness_value, floor, "omega_implicit",
                        "implicit_omega", "opt_omega")

    return {"alpha_implicit": _guard("alpha_implicit", "opt_alpha", ev.method, alpha),
            "omega_implicit": _guard("omega_implicit", "opt_omega", ev.method, omega)}


@dataclass(frozen=True)
class Constant:
    """A constant's safe value and the value attained at a witness state."""

    value: float
    witness: float
    proven: bool


def delta(ev: Evidence) -> Constant:
    """``delta`` of eq:VtildeVdiff1: the smallest ``delta >= 0`` (a sup over ``X1``)."""
    s = side(ev, "delta", "sup")
    return Constant(max(0.0, s.value), max(0.0, s.witness_value), _proven(ev, s))


def kappa(ev: Evidence) -> Constant:
    """``kappa`` of eq:kappa: ``inf lambda_0^+ / lambda_0``."""
    s = side(ev, "kappa", "inf")
    return Constant(s.value, s.witness_value, _proven(ev, s))


def decay_constants(ev: Evidence, N: int, Nt: int,
                    sigma: tuple[float, float, float, float]) -> dict[str, Constant]:
    """``C1..C4`` of Section VI-A for given decay rates (bctr, bunctr, lctr, blctr).

    The smallest ``C1, C2`` and the largest ``C3, C4`` satisfying the bounds over ``X1``
    (:func:`~hcmpc.certificates.formulas.closed_form.sigma_constants`), from the safe and the
    attained sides of the sigma-free ratios.
    """
    want = ([(f"c1[{n}]", "sup") for n in range(N - Nt + 1)]
            + [(f"c2[{n}]", "sup") for n in range(Nt)]
            + [(f"c3[{n}]", "inf") for n in range(N - Nt + 1)]
            + [(f"c4[{n}]", "inf") for n in range(Nt)])
    sides_ = {name: side(ev, name, direction) for name, direction in want}
    safe = sigma_constants({k: s.value for k, s in sides_.items()}, N, Nt, sigma)
    seen = sigma_constants({k: s.witness_value for k, s in sides_.items()}, N, Nt, sigma)
    proven = _proven(ev, *sides_.values())
    return {k: Constant(safe[k], seen[k], proven) for k in safe}


def theorem1(N: int, Nt: int, C: dict[str, Constant], sigma12: tuple[float, float],
             delta_: Constant, method: str, name: str = "alpha_theorem1",
             equation: str = "eq:thm_alpha", statement: str = "",
             resolution: float = ALPHA_TOL) -> Certificate:
    """Theorem 1, eq:thm_alpha (decreasing in ``C1, C2, delta``, so safe constants give a safe alpha)."""
    lemma_horizons(N, Nt)
    s1, s2 = sigma12
    value = theorem1_alpha(C["C1"].value, C["C2"].value, s1, s2, delta_.value, N, Nt)
    seen = theorem1_alpha(C["C1"].witness, C["C2"].witness, s1, s2, delta_.witness, N, Nt)
    used = {"C1": C["C1"].value, "C2": C["C2"].value, "sigma1": s1, "sigma2": s2,
            "delta": delta_.value}
    return alpha_certificate(name, value, method=method, resolution=resolution,
                             proven=C["C1"].proven and C["C2"].proven and delta_.proven,
                             witness_value=seen, gap=abs(value - seen), constants=used,
                             equation=equation, statement=statement)


def reduced(N: int, Nt: int, C: dict[str, Constant], sigma12: tuple[float, float],
            delta_: Constant, method: str, statement: str = "",
            resolution: float = ALPHA_TOL) -> Certificate:
    """eq:alp_red, valid when ``V_Ntilde(x_s)`` keeps ``x_d^*(1|x_s)`` in X1 (``delta = 0``)."""
    lemma_horizons(N, Nt)
    if delta_.value > DELTA_ZERO or delta_.witness > 0.0:
        raise NotApplicable(f"V_Ntilde^Ntilde(x_s) > V_Ntilde(x_s) at some state (delta = "
                            f"{delta_.value:.6g}); eq:alp_red needs x_d^*(1|x_s) in X1")
    s1, s2 = sigma12
    value = reduced_alpha(C["C1"].value, C["C2"].value, s1, s2, N, Nt)
    seen = reduced_alpha(C["C1"].witness, C["C2"].witness, s1, s2, N, Nt)
    return alpha_certificate("alpha_reduced", value, method=method, resolution=resolution,
                             proven=C["C1"].proven and C["C2"].proven and delta_.proven,
                             witness_value=seen, gap=abs(value - seen),
                             constants={"C1": C["C1"].value, "C2": C["C2"].value,
                                        "sigma1": s1, "sigma2": s2},
                             equation="eq:alp_red", statement=statement)


def theorem2(N: int, Nt: int, C: dict[str, Constant], sigma34: tuple[float, float],
             kappa_: Constant, method: str, statement: str = "") -> Certificate:
    """Theorem 2, eq:thm2 (increasing in ``C3, C4, kappa``, so safe constants give a safe omega)."""
    lemma_horizons(N, Nt)
    s3, s4 = sigma34
    value = theorem2_omega(C["C3"].value, C["C4"].value, kappa_.value, s3, s4, N, Nt)
    seen = theorem2_omega(C["C3"].witness, C["C4"].witness, kappa_.witness, s3, s4, N, Nt)
    return omega_certificate("omega_theorem2", value, method=method,
                             proven=C["C3"].proven and C["C4"].proven and kappa_.proven,
                             witness_value=seen, gap=abs(value - seen),
                             constants={"C3": C["C3"].value, "C4": C["C4"].value,
                                        "kappa": kappa_.value, "sigma3": s3, "sigma4": s4},
                             equation="eq:thm2", statement=statement)


def lcss(ev: Evidence, N: int, Nt: int) -> Certificate:
    """Baseline alpha of the earlier constraint-horizon paper, eq:alpha_LCSS.

    ``beta + 1`` is the largest ratio of eq:ass1eq1LCSS and eq:ass1eq2LCSS (our
    ``(N, Ntilde)`` is its ``(N, Ntilde - 1)``); alpha decreases in ``beta``.
    """
    keys = ["lcss_eq1"] + [f"lcss_eq2[{i}]" for i in range(N - Nt + 1)]
    sides_ = [side(ev, k, "sup") for k in keys]
    beta = max(s.value for s in sides_) - 1.0
    beta_seen = max(s.witness_value for s in sides_) - 1.0
    if beta <= 0:
        raise NotApplicable(f"beta = {beta:.6g} <= 0 (eq:ass1eq1LCSS)")
    nt_lcss = Nt - 1
    value = lcss_alpha(beta, N, nt_lcss)
    seen = lcss_alpha(beta_seen, N, nt_lcss) if beta_seen > 0 else value
    worst = max(sides_, key=lambda s: s.value)
    return alpha_certificate("alpha_lcss", value, method=ev.method, proven=_proven(ev, *sides_),
                             resolution=resolution(ev),
                             witness_value=seen, witness_state=worst.witness_state,
                             gap=abs(value - seen),
                             constants={"beta": beta, "Ntilde_lcss": nt_lcss},
                             n_states=ev["lcss_eq1"].n_states, equation="eq:alpha_LCSS",
                             statement=ev.statement)


def consistency(certs: dict[str, Certificate]) -> list[str]:
    """Notes on ``alpha > 1 - omega`` for one pair and horizon-explicit alphas above the direct one."""
    notes = []
    direct = certs.get("alpha_rdp")
    for name in ("alpha_implicit", "alpha_theorem1", "alpha_reduced"):
        c = certs.get(name)
        if (c and direct and c.admissible and c.value is not None and direct.value is not None
                and c.value > direct.value + 1e-9):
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
    return notes
