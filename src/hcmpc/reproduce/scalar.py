"""Section VI-A: the a priori scalar example, end to end.

Reproduces every printed number of VI-A (implicit certificates for (5,3) and
(11,4), the horizon-explicit constants for (6,3), Proposition 4 and the
holdability scan ``N = 6..11`` at ``Ntilde = 4``), the implicit-bounds figure
and the horizon-explicit-bounds figure. All certificates are exact (mpQP
critical regions, extrema at region ends and stationary points).

The decay rates follow the independent cross-check's reading
(``tools/crosscheck_scalar.py``, ``docs/crosscheck-scalar.md``): for the
scan one ``sigma1`` for every ``N``, the smallest flat-region threshold
``min_N sigma1*(N)`` (computed here, 0.407448); ``sigma2 = sigma4 = 0.99``;
``sigma3 = 0.60`` (0.64 at ``(11, 4)``), as printed in the paper.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.certificates import Certificate, certify
from hcmpc.certificates.evidence import decomposition as dec
from hcmpc.certificates.evidence.exact1d import exact_1d
from hcmpc.certificates.formulas import closed_form as formulas
from hcmpc.certificates.formulas.ratios import ratio_set
from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC
from hcmpc.examples import scalar as ex
from hcmpc.exceptions import HCMPCError
from hcmpc.reproduce._common import (
    Check,
    Comparison,
    Progress,
    Timer,
    check_table,
    comparison_table,
    finish,
    fmt,
    md_table,
    need,
    numbers,
    pyplot,
    save,
)

SIGMAS_6_3 = (0.42, 0.99, 0.65, 0.99)
SCAN_NTILDE = 4
SCAN_N = tuple(range(6, 12))
EPSILON = 5.0
SIGMA2 = SIGMA4 = 0.99
STEPS = 300  # closed-loop steps for J (every run from X1 converges within ~110)
MAX_INPUT_COST = ex.R * ex.U_BOUND**2  # max_u 16 u^2 = 400


def _sigma3(N: int) -> float:
    """The paper's sigma3 (0.60 at (9,4), 0.64 at (11,4); 0.60 elsewhere, where it is not given)."""
    return 0.64 if N == 11 else 0.60


def _value(cert: Certificate) -> float:
    """A certificate value the scalar run needs (every VI-A certificate applies)."""
    return need(cert.value, f"{cert.name} ({cert.reason or 'no value'})")


def flat_thresholds(mpc: HCMPC) -> dict[str, float]:
    """``sigma1*`` and ``sigma3*`` of the cross-check: alpha (omega) does not depend on
    ``sigma1`` below ``sigma1*`` (``sigma3`` above ``sigma3*``).

    With ``M_n = sup lambda_n / lambda_0`` and ``R_n = inf lambda_n^+ / lambda_0^+`` over X1
    and ``m = N - Ntilde``: ``C1 sigma1^m = max_n M_n sigma1^(m-n)`` is minimal (``= M_m``)
    for ``sigma1 <= min_n (M_m / M_n)^(1/(m-n))``, and ``C3 sigma3^m = min_n R_n sigma3^(m-n)``
    is maximal (``= R_m``) for ``sigma3 >= max_n (R_m / R_n)^(1/(m-n))``.
    """
    N, Nt = mpc.N, mpc.Ntilde
    m = N - Nt
    ratios = {name: r for name, r in ratio_set(N, Nt, baseline=False).items()
              if name.startswith(("c1[", "c3["))}
    ext = exact_1d(mpc, ratios)
    M = [ext[f"c1[{n}]"].sup.value for n in range(m + 1)]
    R = [ext[f"c3[{n}]"].inf.value for n in range(m + 1)]
    s1 = min((M[m] / M[n]) ** (1.0 / (m - n)) for n in range(m))
    s3 = max((R[m] / R[n]) ** (1.0 / (m - n)) for n in range(m))
    return {"sigma1_star": float(s1), "sigma3_star": float(s3)}


def c2_readings(mpc: HCMPC, sigma2: float, n_grid: int) -> dict[str, Any]:
    """C2 under the two readings of ``x_d^*(n|x_s)`` in the C2 formula, on a grid of X1.

    (a) the optimiser of ``V_{Ntilde-1}(x_s)`` including its terminal state (the HC tail;
    what :mod:`hcmpc.certificates.evidence.decomposition` implements); (b) the optimiser of
    ``V_Ntilde(x_s)``. In both, ``V_{Ntilde-n}`` is evaluated afresh at each state and
    divided by ``lambda_{N-Ntilde} sum_{j=n}^{Ntilde-1} sigma2^(j+1)``. The grid includes the
    ends of X1 (where the (6,3) extremum sits).
    """
    N, Nt = mpc.N, mpc.Ntilde
    grid = np.linspace(-ex.X1_BOUND, ex.X1_BOUND, n_grid)
    grid = grid[np.abs(grid) > 1e-9]
    best = {"a": -np.inf, "b": -np.inf}
    where: dict[str, tuple[float, int] | None] = {"a": None, "b": None}
    for x in grid:
        d = dec.decompose(mpc, np.array([x]))
        bridge = float(d.lambdas[N - Nt])
        if d.short_s is None or d.uc_s is None:
            raise HCMPCError(f"reproduce: auxiliary solve failed at x = {x}: {d.failures}")
        for reading, traj in (("a", d.short_s), ("b", d.uc_s)):
            for n in range(Nt):
                value = d.uc_s.value if n == 0 else mpc.value_uc(Nt - n, traj.states[n])
                r = value / (bridge * formulas.geometric(sigma2, n + 1, Nt))
                if r > best[reading]:
                    best[reading], where[reading] = float(r), (float(x), n)
    return {"C2_a": best["a"], "C2_b": best["b"], "argmax_a": where["a"],
            "argmax_b": where["b"], "n_grid": int(grid.size)}


def _closed_loop_checks(mpc: HCMPC, alpha: float | None, omega: float | None,
                        x0s=ex.X0_SET) -> list[dict[str, Any]]:
    """``V/(1-omega) <= J <= V/alpha`` on simulated closed loops (issue 3's check states)."""
    rows = []
    for x0 in x0s:
        V = mpc.solve(np.array([x0])).value
        run = simulate(mpc, np.array([x0]), STEPS)
        upper = None if not alpha or alpha <= 0 else V / alpha
        lower = V if omega is None else V / (1.0 - omega)
        ok = (upper is None or run.closed_loop_cost <= upper * (1 + 1e-9)) and \
            run.closed_loop_cost >= lower * (1 - 1e-9)
        rows.append({"x0": x0, "V": V, "J": run.closed_loop_cost, "upper": upper, "lower": lower,
                     "holds": bool(ok), "truncated": run.truncated})
    return rows


def _curves(mpc: HCMPC, x0s: np.ndarray) -> dict[str, Any]:
    V, J, trunc = [], [], []
    for x0 in x0s:
        V.append(mpc.solve(np.array([x0])).value)
        run = simulate(mpc, np.array([x0]), STEPS)
        J.append(run.closed_loop_cost)
        trunc.append(run.truncated)
    return {"x0": [float(x) for x in x0s], "V": V, "J": J, "truncated": trunc}


def compute(fast: bool, progress: Progress) -> dict[str, Any]:
    n_x0 = 11 if fast else 41
    x0s = np.linspace(-ex.X1_BOUND, ex.X1_BOUND, n_x0)
    data: dict[str, Any] = {"grid_points": n_x0, "closed_loop_steps": STEPS}

    # --- implicit certificates (Lemma 3 opt_alpha, Lemma 5 opt_omega) -------------------------
    implicit = {}
    for i, (N, Nt) in enumerate(((5, 3), (11, 4))):
        progress(f"implicit certificates ({N},{Nt})", 0.05 + 0.1 * i)
        mpc = HCMPC(ex.problem(N, Nt))
        rep = certify(mpc, x0=ex.X0)
        alpha = _value(rep["alpha_implicit"])
        omega = _value(rep["omega_implicit"])
        curves = _curves(mpc, x0s)
        V = np.array(curves["V"])
        curves["upper"] = (V / alpha).tolist()
        curves["lower"] = (V / (1.0 - omega)).tolist()
        J = np.array(curves["J"])
        implicit[f"({N},{Nt})"] = {
            "N": N, "Ntilde": Nt,
            "alpha_implicit": alpha, "omega_implicit": omega,
            "alpha_implicit_state": rep["alpha_implicit"].worst_state,
            "omega_implicit_state": rep["omega_implicit"].worst_state,
            "alpha_rdp": _value(rep["alpha_rdp"]), "omega_rdp": _value(rep["omega_rdp"]),
            "lower_bound_gain_percent": 100.0 * (1.0 / (1.0 - omega) - 1.0),
            "bounds_hold_on_grid": bool(np.all(J <= V / alpha * (1 + 1e-9))
                                        and np.all(J >= V / (1 - omega) * (1 - 1e-9))),
            "curves": curves,
            "closed_loop_checks": _closed_loop_checks(mpc, alpha, omega),
            "certify": rep.to_dict(),
        }
    data["implicit"] = implicit

    # --- horizon-explicit certificates for (6,3), delta direct ---------------------------------
    progress("horizon-explicit certificates (6,3)", 0.3)
    mpc = HCMPC(ex.problem(6, 3))
    rep = certify(mpc, sigma=SIGMAS_6_3, x0=ex.X0)
    k = numbers(rep.constants)
    alpha, omega = _value(rep["alpha_theorem1"]), _value(rep["omega_theorem2"])
    s1, s2, s3, s4 = SIGMAS_6_3
    curves = _curves(mpc, x0s)
    V = np.array(curves["V"])
    xs = np.array(curves["x0"])
    curves["upper_theorem1"] = (V / alpha).tolist()
    curves["lower_theorem2"] = (V / (1.0 - omega)).tolist()
    curves["upper_prop3"] = [formulas.upper_bound(k["C1"], k["C2"], s1, s2, 6, 3,
                                                  x**2 + MAX_INPUT_COST, alpha) for x in xs]
    curves["lower_prop6"] = [formulas.lower_bound(k["C3"], k["C4"], s3, s4, k["kappa"], 6, 3,
                                                  x**2, omega) for x in xs]
    J = np.array(curves["J"])
    progress("C2 readings at (6,3)", 0.4)
    readings = c2_readings(mpc, s2, 41 if fast else 401)
    for reading in ("a", "b"):
        readings[f"alpha_{reading}"] = formulas.theorem1_alpha(
            k["C1"], readings[f"C2_{reading}"], s1, s2, k["delta"], 6, 3)
    readings["C2_library"] = k["C2"]
    data["explicit_6_3"] = {
        "sigmas": list(SIGMAS_6_3),
        "delta": k["delta"], "kappa": k["kappa"],
        "C1": k["C1"], "C2": k["C2"], "C3": k["C3"], "C4": k["C4"],
        "alpha_theorem1": alpha, "omega_theorem2": omega,
        "lower_bound_gain_percent": 100.0 * (1.0 / (1.0 - omega) - 1.0),
        "flat_thresholds": flat_thresholds(mpc),
        "bounds_hold_on_grid": bool(
            np.all(J <= np.array(curves["upper_theorem1"]) * (1 + 1e-9))
            and np.all(J <= np.array(curves["upper_prop3"]) * (1 + 1e-9))
            and np.all(J >= np.array(curves["lower_theorem2"]) * (1 - 1e-9))
            and np.all(J >= np.array(curves["lower_prop6"]) * (1 - 1e-9))),
        "c2_readings": readings,
        "curves": curves,
        "closed_loop_checks": _closed_loop_checks(mpc, alpha, omega),
        "certify": rep.to_dict(),
    }

    # --- Proposition 4 and the holdability scan N = 6..11, Ntilde = 4 ---------------------------
    progress("flat-region thresholds N = 6..11", 0.5)
    mpcs = {N: HCMPC(ex.problem(N, SCAN_NTILDE)) for N in SCAN_N}
    thresholds = {N: flat_thresholds(mpcs[N]) for N in SCAN_N}
    sigma1 = min(t["sigma1_star"] for t in thresholds.values())
    scan = []
    hold_info: dict[str, Any] = {}
    for i, N in enumerate(SCAN_N):
        progress(f"holdability scan N = {N}", 0.55 + 0.35 * i / len(SCAN_N))
        sig = (sigma1, SIGMA2, _sigma3(N), SIGMA4)
        rep = certify(mpcs[N], sigma=sig, x0=ex.X0, delta="holdability", epsilon=EPSILON)
        k = numbers(rep.constants)
        a_hold = _value(rep["alpha_theorem1"])
        a_quad = formulas.theorem1_alpha(k["C1"], k["C2"], sigma1, SIGMA2, k["delta_quadratic"],
                                         N, SCAN_NTILDE)
        a_printed = formulas.theorem1_alpha(k["C1"], k["C2"], sigma1, SIGMA2, 5.53, N,
                                            SCAN_NTILDE)
        a_direct = formulas.theorem1_alpha(k["C1"], k["C2"], sigma1, SIGMA2, k["delta"], N,
                                           SCAN_NTILDE)
        row: dict[str, Any] = {"N": N, "Ntilde": SCAN_NTILDE, "sigma1": sigma1, "sigma2": SIGMA2,
               "sigma3": _sigma3(N), "sigma4": SIGMA4, **thresholds[N],
               "C1": k["C1"], "C2": k["C2"], "C3": k["C3"], "C4": k["C4"], "kappa": k["kappa"],
               "delta_direct": k["delta"], "delta_holdability": k["delta_holdability"],
               "delta_quadratic": k["delta_quadratic"],
               "alpha_delta_holdability": a_hold, "alpha_delta_quadratic": a_quad,
               "alpha_delta_direct": a_direct, "alpha_delta_5_53_printed": a_printed,
               "omega_theorem2": _value(rep["omega_theorem2"]),
               "alpha_rdp": _value(rep["alpha_rdp"]),
               "alpha_implicit": _value(rep["alpha_implicit"])}
        scan.append(row)
        if N == SCAN_NTILDE + 2:
            hold_info = {"c": k["c"], "delta": k["delta_holdability"],
                         "delta_quadratic": k["delta_quadratic"], "epsilon": EPSILON}
        if N in (9, 11):
            row["closed_loop_checks"] = _closed_loop_checks(mpcs[N], a_hold, row["omega_theorem2"])
    first = {}
    for key in ("alpha_delta_holdability", "alpha_delta_quadratic"):
        first[key] = next((r["N"] for r in scan if r[key] is not None and r[key] > 0), None)
    # (9,4) with the paper's printed sigma1 = 0.41 and with 0.4078
    variants = {}
    for label, s in (("0.41", 0.41), ("0.4078", 0.4078)):
        rep = certify(mpcs[9], sigma=(s, SIGMA2, 0.60, SIGMA4), x0=ex.X0,
                      delta="holdability", epsilon=EPSILON)
        variants[label] = {"sigma1": s, "C1": rep.constants["C1"],
                           "alpha_theorem1": _value(rep["alpha_theorem1"])}
    data["holdability"] = {**hold_info, "sigma1_rule": "min over N = 6..11 of sigma1*(N)",
                           "sigma1": sigma1, "scan": scan, "first_N_alpha_positive": first,
                           "sigma1_variants_9_4": variants}
    progress("scalar computations done", 0.92)
    return data


# --- paper numbers ----------------------------------------------------------------------------


def comparisons(data: dict[str, Any]) -> list[Comparison]:
    i53, i114 = data["implicit"]["(5,3)"], data["implicit"]["(11,4)"]
    e = data["explicit_6_3"]
    h = data["holdability"]
    scan = {r["N"]: r for r in h["scan"]}
    r9, r11 = scan[9], scan[11]
    s1note = (f"one sigma1 = {h['sigma1']:.6f} for all N (smallest flat-region threshold); "
              "the paper prints 0.41")
    rows = [
        Comparison("implicit_5_3.alpha", "(5,3) alpha, implicit (opt_alpha)", i53["alpha_implicit"],
                   "0.138", "attained on a region boundary x = ±4.398765"),
        Comparison("implicit_5_3.omega", "(5,3) omega, implicit (opt_omega)", i53["omega_implicit"],
                   "0.256"),
        Comparison("implicit_5_3.gain", "(5,3) V/(1-omega) above V [%]",
                   i53["lower_bound_gain_percent"], "34.4"),
        Comparison("implicit_11_4.alpha", "(11,4) alpha, implicit", i114["alpha_implicit"], "0.998",
                   "the paper rounds 0.997611 up"),
        Comparison("implicit_11_4.omega", "(11,4) omega, implicit", i114["omega_implicit"], "0.001",
                   "0.000881 printed as 0.001"),
        Comparison("explicit_6_3.delta", "(6,3) delta (eq:VtildeVdiff1, direct)", e["delta"],
                   "0.014"),
        Comparison("explicit_6_3.kappa", "(6,3) kappa", e["kappa"], "0.55"),
        Comparison("explicit_6_3.C1", "(6,3) C1 (sigma1 = 0.42)", e["C1"], "1.2"),
        Comparison("explicit_6_3.C2", "(6,3) C2 (sigma2 = 0.99)", e["C2"], "3.7",
                   "reading (a): V_{Ntilde-1}(x_s) trajectory incl. terminal state"),
        Comparison("explicit_6_3.C3", "(6,3) C3 (sigma3 = 0.65)", e["C3"], "0.32"),
        Comparison("explicit_6_3.C4", "(6,3) C4 (sigma4 = 0.99)", e["C4"], "0.92"),
        Comparison("explicit_6_3.alpha", "(6,3) alpha, Theorem 1", e["alpha_theorem1"], "0.671444"),
        Comparison("explicit_6_3.omega", "(6,3) omega, Theorem 2", e["omega_theorem2"], "0.043186"),
        Comparison("explicit_6_3.gain", "(6,3) V/(1-omega) above V [%]",
                   e["lower_bound_gain_percent"], "4.51"),
        Comparison("prop4.c", "Prop. 4 local constant c (Ntilde = 4, eps = 5)", h["c"], "6.53"),
        Comparison("prop4.delta", "Prop. 4 delta = c - 1", h["delta"], "5.53"),
        Comparison("prop4.delta_quadratic", "Prop. 4 delta, quadratic specialisation",
                   h["delta_quadratic"], "33"),
        Comparison("scan.first_N", "first N in 6..11 with alpha > 0 (delta = 5.53)",
                   h["first_N_alpha_positive"]["alpha_delta_holdability"], "9"),
        Comparison("scan_9_4.C1", "(9,4) C1", r9["C1"], "1.01", s1note),
        Comparison("scan_9_4.C2", "(9,4) C2", r9["C2"], "1.91"),
        Comparison("scan_9_4.C3", "(9,4) C3 (sigma3 = 0.60)", r9["C3"], "0.15"),
        Comparison("scan_9_4.C4", "(9,4) C4", r9["C4"], "0.47"),
        Comparison("scan_9_4.sigma1", "(9,4) sigma1", h["sigma1"], "0.41",
                   "0.41 is a rounded value: exactly 0.41 gives C1 = "
                   f"{h['sigma1_variants_9_4']['0.41']['C1']:.4f}, alpha = "
                   f"{h['sigma1_variants_9_4']['0.41']['alpha_theorem1']:.4f}"),
        Comparison("scan_9_4.kappa", "(9,4) kappa", r9["kappa"], "0.41"),
        Comparison("scan_9_4.alpha", "(9,4) alpha, Theorem 1 (delta = 5.53)",
                   r9["alpha_delta_holdability"], "0.51"),
        Comparison("scan_9_4.alpha_sigma1_0.41", "(9,4) alpha with sigma1 = 0.41 exactly",
                   h["sigma1_variants_9_4"]["0.41"]["alpha_theorem1"], "0.51",
                   "shown to explain the rounding: the printed sigma1 taken literally does not "
                   "reproduce 0.51", primary=False),
        Comparison("scan_9_4.alpha_sigma1_0.4078", "(9,4) alpha with sigma1 = 0.4078",
                   h["sigma1_variants_9_4"]["0.4078"]["alpha_theorem1"], "0.51"),
        Comparison("scan_9_4.omega", "(9,4) omega, Theorem 2", r9["omega_theorem2"], "0.002148"),
        Comparison("scan_11_4.C3", "(11,4) C3 (sigma3 = 0.64)", r11["C3"], "0.04"),
        Comparison("scan_11_4.alpha", "(11,4) alpha, Theorem 1 (delta = 5.53)",
                   r11["alpha_delta_holdability"], "0.92"),
        Comparison("scan_11_4.alpha_33", "(11,4) alpha, Theorem 1 (delta = 33)",
                   r11["alpha_delta_quadratic"], "0.54"),
        Comparison("scan_11_4.omega", "(11,4) omega, Theorem 2", r11["omega_theorem2"], "0.000344"),
    ]
    return rows


def checks(data: dict[str, Any], rows: list[Comparison]) -> list[Check]:
    primary = [r for r in rows if r.primary]
    failed = [r.quantity for r in primary if not r.match]
    out = [Check("printed_numbers", "every printed number of VI-A matches at the paper's printed "
                 "precision", not failed, f"{len(primary) - len(failed)} of {len(primary)} match"
                 + (f"; not: {', '.join(failed)}" if failed else ""), required=True)]
    for key, block in data["implicit"].items():
        cl = block["closed_loop_checks"]
        out.append(Check(f"implicit_{key}", f"{key}: V/(1-omega) <= J <= V/alpha (implicit)",
                         block["bounds_hold_on_grid"] and all(r["holds"] for r in cl),
                         f"{data['grid_points']} x0 on X1 and x0 in {list(ex.X0_SET)}", required=True))
    e = data["explicit_6_3"]
    out.append(Check("explicit_6_3", "(6,3): Prop. 6 and Theorem 2 below J, Theorem 1 and "
                     "Prop. 3 above J", e["bounds_hold_on_grid"]
                     and all(r["holds"] for r in e["closed_loop_checks"]),
                     f"{data['grid_points']} x0 on X1 and x0 in {list(ex.X0_SET)}", required=True))
    for r in data["holdability"]["scan"]:
        if "closed_loop_checks" in r:
            out.append(Check(f"scan_{r['N']}_4", f"({r['N']},4): V/(1-omega) <= J <= V/alpha "
                             "(Theorem 1 with delta 5.53, Theorem 2)",
                             all(c["holds"] for c in r["closed_loop_checks"]),
                             f"x0 in {list(ex.X0_SET)}", required=True))
    return out


# --- figures and report -----------------------------------------------------------------------


def figures(data: dict[str, Any], out_dir: Path) -> dict[str, str]:
    plt = pyplot()
    names = {}
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 8.0), sharex=True)
    for ax, (key, block) in zip(axes, data["implicit"].items()):
        c = block["curves"]
        x = c["x0"]
        ax.plot(x, c["upper"], "-", color="tab:red", label=r"upper bound $V_N^{\tilde N}/\alpha$")
        ax.plot(x, c["J"], "o", ms=4, color="k",
                label=r"closed loop $J_\infty^{N,\tilde N}$ (simulated)")
        ax.plot(x, c["lower"], "-", color="tab:blue",
                label=r"lower bound $V_N^{\tilde N}/(1-\omega)$")
        ax.plot(x, c["V"], "--", color="tab:gray", label=r"naive lower bound $V_N^{\tilde N}$")
        ax.set_title(f"{'(a)' if key == '(5,3)' else '(b)'} $(N,\\tilde N)={key}$: "
                     f"$\\alpha={block['alpha_implicit']:.3f}$, "
                     f"$\\omega={block['omega_implicit']:.3f}$"
                     " (implicit, uniform on $\\mathcal{X}_1$)")
        ax.set_ylabel("cost (dimensionless)")
        ax.legend(loc="upper center")
        if key == "(11,4)":
            spread = 100.0 * (1.0 / block["alpha_implicit"] - 1.0)
            ax.text(0.02, 0.04, f"the four curves lie within {spread:.2f} % of V",
                    transform=ax.transAxes, fontsize=9)
    axes[-1].set_xlabel(r"initial state $x_0 \in \mathcal{X}_1 = [-5, 5]$ (dimensionless)")
    names["implicit"] = save(fig, out_dir, "scalar_implicit_bounds.png")

    e = data["explicit_6_3"]
    c = e["curves"]
    fig, ax = plt.subplots(figsize=(7.0, 5.6))
    x = c["x0"]
    ax.plot(x, c["upper_prop3"], "-", color="tab:orange", label="upper bound, Prop. 3 (eq:cl_ub)")
    ax.plot(x, c["upper_theorem1"], "-", color="tab:red",
            label=r"upper bound $V/\alpha$, Theorem 1")
    ax.plot(x, c["J"], "o", ms=4, color="k", label=r"closed loop $J_\infty$ (simulated)")
    ax.plot(x, c["lower_theorem2"], "-", color="tab:blue",
            label=r"lower bound $V/(1-\omega)$, Theorem 2")
    ax.plot(x, c["V"], "--", color="tab:gray", label=r"$V_6^3$")
    ax.plot(x, c["lower_prop6"], "-", color="tab:cyan", label="lower bound, Prop. 6 (eq:cl_lb)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel(r"initial state $x_0$ (dimensionless)")
    ax.set_ylabel("cost (dimensionless, symlog scale)")
    ax.set_title(f"$(N,\\tilde N)=(6,3)$, $\\delta$ direct: $\\alpha={e['alpha_theorem1']:.6f}$, "
                 f"$\\omega={e['omega_theorem2']:.6f}$")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize=8)
    names["explicit"] = save(fig, out_dir, "scalar_explicit_bounds_6_3.png")

    h = data["holdability"]
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    Ns = [r["N"] for r in h["scan"]]
    ax.plot(Ns, [r["alpha_delta_direct"] for r in h["scan"]], "s-", color="tab:green",
            label=r"$\delta$ direct (eq:VtildeVdiff1) $= 0$")
    ax.plot(Ns, [r["alpha_delta_holdability"] for r in h["scan"]], "o-", color="tab:red",
            label=fr"$\delta = c-1 = {h['delta']:.2f}$ (Prop. 4)")
    ax.plot(Ns, [r["alpha_delta_quadratic"] for r in h["scan"]], "^-", color="tab:purple",
            label=fr"$\delta = {h['delta_quadratic']:.0f}$ (Prop. 4, quadratic)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-2.5, 1.05)
    ax.set_xlabel(r"prediction horizon $N$ ($\tilde N = 4$)")
    ax.set_ylabel(r"$\alpha$ of Theorem 1 (dimensionless)")
    ax.set_title(fr"Theorem 1 $\alpha$ vs $N$, $\sigma_1={h['sigma1']:.6f}$ "
                 "(values below -2.5 off scale)")
    ax.legend(loc="lower right")
    names["scan"] = save(fig, out_dir, "scalar_holdability_scan.png")
    return names


def report(data: dict[str, Any], rows: list[Comparison], chk: list[Check],
           figs: dict[str, str], runtime: float, fast: bool) -> str:
    h = data["holdability"]
    e = data["explicit_6_3"]
    r = e["c2_readings"]
    n_match = sum(1 for x in rows if x.match and x.primary)
    n_cmp = sum(1 for x in rows if x.match is not None and x.primary)
    lines = [
        "# Section VI-A: the a priori scalar example",
        "",
        f"`x+ = 1.5 x + u`, `l = x^2 + 16 u^2`, X1 = [-5, 5], X2 = [-15, 15], U = [-5, 5]. "
        f"All certificates exact (mpQP). Runtime of this run: **{runtime:.1f} s**"
        + (" (fast mode)" if fast else "") + ".",
        "",
        (f"**{n_match} of {n_cmp} printed numbers match at the paper's printed precision.** "
        "Rows marked *(extra)* are not printed results but alternative readings shown to "
        "explain a rounding; docs/reproduction.md explains each reading."),
        "",
        "## Paper numbers",
        "",
        comparison_table(rows),
        "",
        "## Implicit certificates",
        "",
        f"![implicit bounds]({figs['implicit']})",
        "",
        "## Horizon-explicit certificates for (6,3)",
        "",
        md_table(["quantity", "value"], [
            ["sigmas (1..4)", ", ".join(f"{s:g}" for s in e["sigmas"])],
            ["delta (direct)", e["delta"]], ["kappa", e["kappa"]],
            ["C1, C2, C3, C4", ", ".join(fmt(e[k]) for k in ("C1", "C2", "C3", "C4"))],
            ["alpha (Theorem 1)", e["alpha_theorem1"]], ["omega (Theorem 2)", e["omega_theorem2"]],
            ["sigma1* (alpha flat for sigma1 below)", e["flat_thresholds"]["sigma1_star"]],
            ["sigma3* (omega flat for sigma3 above)", e["flat_thresholds"]["sigma3_star"]],
        ]),
        "",
        ("C2 readings (`x_d^*(n|x_s)` in the C2 formula; grid of "
        f"{r['n_grid']} states incl. the ends of X1):"),
        "",
        md_table(["reading", "C2", "alpha (Theorem 1)"], [
            ["(a) optimiser of V_{Ntilde-1}(x_s), incl. terminal state (library)", r["C2_a"],
             r["alpha_a"]],
            ["(b) optimiser of V_Ntilde(x_s)", r["C2_b"], r["alpha_b"]],
        ]),
        "",
        f"![explicit bounds]({figs['explicit']})",
        "",
        "## Proposition 4 and the holdability scan (Ntilde = 4)",
        "",
        (f"c = {fmt(h['c'])}, delta = c - 1 = {fmt(h['delta'])}, quadratic specialisation "
        f"delta = {fmt(h['delta_quadratic'])} (eps = {h['epsilon']:g}). "
        f"sigma1 = {fmt(h['sigma1'])} for every N ({h['sigma1_rule']}), sigma2 = sigma4 = 0.99, "
        "sigma3 = 0.60 (0.64 at N = 11). The direct delta of eq:VtildeVdiff1 is 0 for every N."),
        "",
        md_table(["N", "sigma1*", "C1", "C2", "C3", "C4", "kappa",
                  f"alpha (delta {h['delta']:.6g})", "alpha (delta 5.53 as printed)",
                  "alpha (delta 33)", "alpha (delta direct = 0)", "omega (Thm 2)"],
                 [[x["N"], x["sigma1_star"], x["C1"], x["C2"], x["C3"], x["C4"], x["kappa"],
                   x["alpha_delta_holdability"], x["alpha_delta_5_53_printed"],
                   x["alpha_delta_quadratic"], x["alpha_delta_direct"], x["omega_theorem2"]]
                  for x in h["scan"]]),
        "",
        ("First N with alpha > 0: "
        f"{h['first_N_alpha_positive']['alpha_delta_holdability']} (delta 5.53), "
        f"{h['first_N_alpha_positive']['alpha_delta_quadratic']} (delta 33)."),
        "",
        md_table(["(9,4) with sigma1 =", "C1", "alpha (delta 5.53)"],
                 [[k, v["C1"], v["alpha_theorem1"]] for k, v in h["sigma1_variants_9_4"].items()]
                 + [[fmt(h["sigma1"]) + " (rule)", next(x for x in h["scan"] if x["N"] == 9)["C1"],
                     next(x for x in h["scan"] if x["N"] == 9)["alpha_delta_holdability"]]]),
        "",
        f"![holdability scan]({figs['scan']})",
        "",
        "## Checks",
        "",
        check_table(chk),
        "",
    ]
    return "\n".join(lines)


def run(out_dir: Path, fast: bool, progress: Progress) -> dict[str, Any]:
    timer = Timer()
    data = compute(fast, progress)
    progress("scalar figures", 0.95)
    figs = figures(data, out_dir)
    rows = comparisons(data)
    chk = checks(data, rows)
    return finish("scalar", "VI-A", out_dir, fast, timer, data, figs, rows, chk,
                  lambda runtime: report(data, rows, chk, figs, runtime, fast), progress)
