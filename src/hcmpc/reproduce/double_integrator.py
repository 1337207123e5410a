"""Section VI-B, linear comparison: the planar double integrator, a posteriori.

For ``N = 10`` and ``N = 20`` and every ``Ntilde = 2..N-1`` (Theorem 1's range), along
the closed loop from ``X0``: alpha of Theorem 1 with delta direct (eq:VtildeVdiff1),
Theorem 1 with the delta of Proposition 4, and the baseline alpha of the earlier
constraint-horizon paper (eq:alpha_LCSS), against the number of predicted states
constrained in X1 (``N - Ntilde + 1`` for both methods by the library's index
mapping), and for ``N = 20`` the bound ``V/alpha`` against ``J``.

The paper gives neither the sample time nor the weights (hcmpc: ``dt = 0.2``,
``Q = 10 I``, ``R = I``). With them no CBF constraint is active beyond the first
predicted state, so delta = 0 and J is the same for every Ntilde; this run verifies
and states that. To exercise the heterogeneous part of Theorem 1 it adds a variant
in which tail constraints bind (``speed-limit``: ``vx <= 0.3`` added to X1; see
:func:`hcmpc.examples.double_integrator.speed_limit_variant`).

Proposition 4 along the trajectory
----------------------------------
Its bridge needs ``z_s = f(x_s, u0) in X1`` and ``f(z_s, u1) = x_d^*(2|x_s)``. One-step
holding (``z_s = x_s``, the library default and the quadratic specialisation) needs
``B u0 = (I - A) x_s``, i.e. zero velocity: not applicable here. With two steps the map
``(u0, u1) -> x_2 = A^2 x_s + A B u0 + B u1`` is square and invertible
(``det [AB B] = dt^3``), so the bridge is unique and equals the first two steps of
the optimiser of ``V_Ntilde(x_s)``: it exists exactly where ``x_d^*(1|x_s) in X1``.
We evaluate eq:deltaeq over the switching states the closed loop visits (the
``eps`` split does not matter a posteriori: ``delta = max(c, sup rho) - 1 = sup rho - 1``)
and report Proposition 4 as not applicable where some visited ``x_s`` has no bridge.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.certificates import certify
from hcmpc.certificates.evidence.holdability import holdability_ratio, linear_two_step_bridge
from hcmpc.certificates.formulas import closed_form as formulas
from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC
from hcmpc.examples import double_integrator as ex
from hcmpc.models import LinearDynamics, QuadraticCost
from hcmpc.problem import HCMPCProblem
from hcmpc.reproduce._common import (
    Check,
    Progress,
    Timer,
    check_table,
    finish,
    fmt,
    md_table,
    numbers,
    pyplot,
    save,
)

HORIZONS = (10, 20)
THRESHOLD = 1e-5
ACTIVE_TOL = 1e-8
VX_LIMIT = ex.VX_LIMIT
speed_limit_variant = ex.speed_limit_variant


VARIANTS: dict[str, tuple[str, Callable[[int, int], HCMPCProblem]]] = {
    "paper": ("the paper's example (dt 0.2, Q = 10 I, R = I)", ex.problem),
    "speed-limit": (f"variant with vx <= {VX_LIMIT} in X1 (tail constraints bind)",
                    speed_limit_variant),
}


def _linear(mpc: HCMPC) -> tuple[np.ndarray, np.ndarray]:
    dyn = mpc.problem.dynamics
    if not isinstance(dyn, LinearDynamics):
        raise TypeError("the double-integrator study needs linear dynamics")
    return dyn.A, dyn.B


def prop4_along(mpc: HCMPC, switching: list[np.ndarray]) -> dict[str, Any]:
    """eq:deltaeq over the visited switching states with the two-step bridge."""
    bridge = linear_two_step_bridge(mpc)
    cost = mpc.problem.cost
    if not isinstance(cost, QuadraticCost):
        raise TypeError("min_v l(x_s, v) = x_s' Q x_s needs a quadratic cost")
    Q = cost.Q
    A, B = _linear(mpc)
    sup, n_used, n_small, without, holdable = -np.inf, 0, 0, [], 0
    for x_s in switching:
        if float(x_s @ Q @ x_s) < THRESHOLD:
            n_small += 1
            continue
        u_hold, *_ = np.linalg.lstsq(B, x_s - A @ x_s, rcond=None)
        if np.linalg.norm(A @ x_s + B @ u_hold - x_s) <= 1e-9 * (1 + np.linalg.norm(x_s)):
            holdable += 1
        pair = holdability_ratio(mpc, x_s, bridge)
        if pair is None:
            without.append(x_s)
            continue
        n_used += 1
        sup = max(sup, pair[0] / pair[1])
    n_checked = n_used + len(without)
    out: dict[str, Any] = {"n_switching_states": len(switching), "n_discarded": n_small,
                           "n_with_bridge": n_used, "n_without_bridge": len(without),
                           "n_one_step_holdable": holdable,
                           "sup_ratio": None if n_used == 0 else float(sup)}
    if without:
        out.update(applicable=False, delta=None, c=None, reason=(
            f"no bridge at {len(without)} of {n_checked} switching states: x_d^*(1|x_s) leaves "
            "X1 there and the two-step bridge is unique"))
    elif n_used == 0:
        out.update(applicable=False, delta=None, c=None, reason="no switching state above the "
                   "denominator threshold")
    else:
        c = max(1.0, float(sup))
        out.update(applicable=True, delta=c - 1.0, c=c, reason=None)
    out["quadratic_specialisation"] = (
        "not applicable: z_s = x_s needs B u0 = (I - A) x_s (zero velocity); holdable at "
        f"{holdable} of {n_checked} switching states")
    return out


def _activity(mpc: HCMPC, sols) -> dict[str, Any]:
    """Active X1 parts at predicted states ``x(j|x_k)``, ``j = 1`` and ``2 <= j <= N-Ntilde+1``."""
    N, Nt = mpc.N, mpc.Ntilde
    X1 = mpc.problem.X1
    parts = getattr(X1, "parts", (X1,))
    out: dict[str, Any] = {}
    for part in parts:
        first = beyond = 0
        min_slack_beyond = np.inf
        for sol in sols:
            for j in range(1, N - Nt + 2):
                res = part.residual(sol.states[j], sol.states[j - 1])
                worst = float(np.max(res))
                active = worst > -ACTIVE_TOL
                if j == 1:
                    first += int(active)
                else:
                    beyond += int(active)
                    min_slack_beyond = min(min_slack_beyond, -worst)
        out[getattr(part, "name", type(part).__name__)] = {"active_at_first": first, "active_beyond_first": beyond,
                          "min_slack_beyond_first": float(min_slack_beyond)}
    return out


def case(factory, N: int, Nt: int, steps: int) -> dict[str, Any]:
    mpc = HCMPC(factory(N, Nt))
    rep = certify(mpc, mode="a-posteriori", x0=ex.X0, steps=steps)
    # the certificate's own closed loop (kept with its solutions), not a second simulation
    run = rep.closed_loop if rep.closed_loop is not None else simulate(
        mpc, ex.X0, steps, keep_solutions=True)
    last = run.converged_step if run.converged_step is not None else run.steps
    sols = run.solutions[: min(last, len(run.solutions))]
    c, k, b = rep.certificates, numbers(rep.constants), rep.bounds
    p4 = prop4_along(mpc, [s.states[N - Nt + 1] for s in sols])
    t1 = c["alpha_theorem1"]
    a_p4 = None
    if p4["applicable"] and t1.value is not None:
        a_p4 = formulas.theorem1_alpha(k["C1"], k["C2"], k["sigma1"], k["sigma2"], p4["delta"],
                                       N, Nt)
    V, J = b["value"], b.get("closed_loop_cost")
    lcss = c["alpha_lcss"]
    times = run.solve_time_stats()
    return {
        "N": N, "Ntilde": Nt, "constrained_states": N - Nt + 1,
        "alpha_theorem1": None if t1.value is None else float(t1.value),
        "alpha_theorem1_admissible": t1.admissible, "alpha_theorem1_reason": t1.reason or None,
        "alpha_theorem1_prop4": a_p4,
        "alpha_theorem1_prop4_admissible": bool(a_p4 is not None and 0 < a_p4 <= 1),
        "prop4": p4,
        "alpha_lcss": None if lcss.value is None else float(lcss.value),
        "alpha_lcss_admissible": lcss.admissible, "beta_lcss": k.get("beta_lcss"),
        "alpha_rdp": None if c["alpha_rdp"].value is None else float(c["alpha_rdp"].value),
        "alpha_implicit": c["alpha_implicit"].value,
        "delta": k.get("delta"), "C1": k.get("C1"), "C2": k.get("C2"), "sigma1": k.get("sigma1"),
        "sigma2": k.get("sigma2"), "n_discarded_states": k.get("n_discarded_states"),
        "value": V, "closed_loop_cost": J, "converged_step": run.converged_step,
        "upper_theorem1": V / t1.value if t1.admissible else None,
        "upper_lcss": V / lcss.value if lcss.admissible else None,
        "upper_rdp": V / c["alpha_rdp"].value if c["alpha_rdp"].admissible else None,
        "mean_solve_ms": times["mean"], "max_solve_ms": times["max"],
        "activity": _activity(mpc, sols), "notes": list(rep.notes),
        "trajectory": run.states[: last + 1] if Nt in (2, N - 1) else None,
    }


def compute(fast: bool, progress: Progress) -> dict[str, Any]:
    steps = 100
    plan = []
    for variant in VARIANTS:
        for N in HORIZONS:
            nts = list(range(2, N))
            if fast and N == 20:
                nts = [2, 5, 10, 15, 19]
            plan += [(variant, N, nt) for nt in nts]
    total = len(plan)
    data: dict[str, Any] = {"steps": steps, "x0": ex.X0, "variants": {}}
    for i, (variant, N, nt) in enumerate(plan):
        progress(f"{variant} N={N} Ntilde={nt}", i / total)
        block = data["variants"].setdefault(variant, {"description": VARIANTS[variant][0],
                                                      "horizons": {}})
        block["horizons"].setdefault(str(N), []).append(case(VARIANTS[variant][1], N, nt, steps))
    return data


# --- checks -----------------------------------------------------------------------------------


def _rows(data, variant, N) -> list[dict[str, Any]]:
    return data["variants"][variant]["horizons"][str(N)]


def checks(data: dict[str, Any]) -> list[Check]:
    out = []
    paper = [r for N in HORIZONS for r in _rows(data, "paper", N)]
    beyond = sum(r["activity"]["sets.cbf"]["active_beyond_first"] for r in paper)
    first = sum(r["activity"]["sets.cbf"]["active_at_first"] for r in paper)
    slack = min(r["activity"]["sets.cbf"]["min_slack_beyond_first"] for r in paper)
    out.append(Check("paper.cbf_inactive", "paper example: no CBF constraint active beyond the "
                     "first predicted state at any closed-loop step", beyond == 0,
                     f"{beyond} activations beyond x(1|x_k) over all (N, Ntilde) and steps "
                     f"(min slack {slack:.3g}); {first} at x(1|x_k)"))
    dmax = max(r["delta"] or 0.0 for r in paper)
    out.append(Check("paper.delta_zero", "paper example: delta = 0 for every (N, Ntilde)",
                     dmax <= 1e-9, f"max delta = {fmt(dmax)}"))
    for N in HORIZONS:
        J = [r["closed_loop_cost"] for r in _rows(data, "paper", N)]
        out.append(Check(f"paper.J_constant_{N}", f"paper example, N = {N}: J the same for "
                         "every Ntilde", float(np.ptp(J)) <= 1e-6 * max(J),
                         f"J = {fmt(min(J), 10)} .. {fmt(max(J), 10)}"))
    for variant in VARIANTS:
        for N in HORIZONS:
            rows = _rows(data, variant, N)
            t1 = [r for r in rows if r["alpha_theorem1_admissible"]]
            base = [r for r in rows if r["alpha_lcss_admissible"]]
            above = [r for r in rows if r["alpha_theorem1"] is not None and
                     r["alpha_lcss"] is not None and r["alpha_theorem1"] > r["alpha_lcss"]]
            tag = f"{variant}, N = {N}"
            out.append(Check(f"{variant}.{N}.above", f"{tag}: Theorem 1 alpha above the baseline",
                             len(above) == len(rows), f"at {len(above)} of {len(rows)} Ntilde"))
            out.append(Check(f"{variant}.{N}.wider", f"{tag}: Theorem 1 admissible over a wider "
                             "range of constrained states than the baseline",
                             len(t1) > len(base) and {r["Ntilde"] for r in base} <=
                             {r["Ntilde"] for r in t1},
                             f"Theorem 1 admissible at {len(t1)} of {len(rows)} Ntilde, baseline "
                             f"at {len(base)} (constrained states "
                             f"{_ranges([r['constrained_states'] for r in base])})"))
            p4 = [r for r in rows if r["alpha_theorem1_prop4"] is not None]
            if p4:
                below_t1 = [r for r in p4 if r["prop4"]["delta"] >= (r["delta"] or 0.0)
                            and r["alpha_theorem1_prop4"] <= r["alpha_theorem1"]]
                lower_lcss = [r for r in p4 if r["alpha_lcss"] is not None
                              and r["alpha_theorem1_prop4"] < r["alpha_lcss"]]
                n_adm = sum(r["alpha_theorem1_prop4_admissible"] for r in p4)
                where = f"applicable at {len(p4)} of {len(rows)} Ntilde"
                out.append(Check(f"{variant}.{N}.prop4_delta", f"{tag}: the Prop. 4 delta is more "
                                 "conservative than the direct one (smaller Theorem 1 alpha, "
                                 "inapplicability region extended)", len(below_t1) == len(p4),
                                 f"{where}; delta and alpha ordered so at {len(below_t1)}; "
                                 f"admissible at {n_adm} (direct delta: "
                                 f"{sum(r['alpha_theorem1_admissible'] for r in rows)})"))
                out.append(Check(f"{variant}.{N}.prop4_lcss", f"{tag}: Theorem 1 with the Prop. 4 "
                                 "delta below the baseline (the most conservative method)",
                                 len(lower_lcss) == len(p4),
                                 f"{where}; below the baseline at {len(lower_lcss)}"))
            else:
                out.append(Check(f"{variant}.{N}.prop4_delta", f"{tag}: Theorem 1 with the Prop. 4 "
                                 "delta the most conservative", None,
                                 "Proposition 4 not applicable at any Ntilde: "
                                 + rows[-1]["prop4"]["reason"]))
            seq = sorted(rows, key=lambda r: -r["constrained_states"])
            J = [r["closed_loop_cost"] for r in seq]
            ok = all(b >= a - 1e-9 * abs(a) for a, b in itertools.pairwise(J))
            out.append(Check(f"{variant}.{N}.cost", f"{tag}: HC-MPC closed-loop cost "
                             "non-decreasing as fewer states are constrained", ok,
                             f"J from {fmt(J[0], 9)} ({seq[0]['constrained_states']} states) to "
                             f"{fmt(J[-1], 9)} ({seq[-1]['constrained_states']} states)"))
    dvar = max(r["delta"] or 0.0 for N in HORIZONS for r in _rows(data, "speed-limit", N))
    out.append(Check("speed-limit.delta", "speed-limit variant: delta > 0 (tail constraints bind)",
                     dvar > 0, f"max delta = {fmt(dvar)}", required=True))
    return out


def _ranges(values: list[int]) -> str:
    if not values:
        return "none"
    v = sorted(values)
    return f"{v[0]}..{v[-1]}" if v == list(range(v[0], v[-1] + 1)) else ", ".join(map(str, v))


# --- figures and report -----------------------------------------------------------------------


def _alpha_figure(plt, data, variant, out_dir: Path) -> str:
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 8.8))
    low = -1.0
    for ax, N in zip(axes, HORIZONS):
        rows = _rows(data, variant, N)
        x = np.array([r["constrained_states"] for r in rows])
        series = [("alpha_theorem1", "Theorem 1, $\\delta$ direct (eq:VtildeVdiff1)", "tab:red",
                   "o"),
                  ("alpha_theorem1_prop4",
                   "Theorem 1, $\\delta$ of Prop. 4 (two-step bridge; gap: not applicable)",
                   "tab:purple", "^"),
                  ("alpha_lcss", "baseline [do2025constraint] (eq:alpha_LCSS)", "tab:blue", "s"),
                  ("alpha_rdp", "direct RDP check (eq:dyn_prog), reference", "tab:gray", ".")]
        for key, label, color, marker in series:
            y = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
            if np.all(np.isnan(y)):
                ax.plot([], [], marker, color=color, label=label + ": not applicable")
                continue
            ls = ":" if key == "alpha_rdp" else "-"
            ax.plot(x, np.where(y >= low, y, np.nan), ls, marker=marker, color=color, label=label,
                    ms=5)
            off = y < low
            if np.any(off):
                ax.plot(x[off], np.full(off.sum(), low + 0.03), "v", color=color, ms=6,
                        alpha=0.6)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylim(low, 1.05)
        ax.set_xlabel(r"number of predicted states constrained in $\mathcal{X}_1$ ($N-\tilde N+1$)")
        ax.set_ylabel(r"$\alpha$ (dimensionless)")
        ax.set_title(f"N = {N}: {VARIANTS[variant][0]}\n"
                     r"($\blacktriangledown$ at the bottom: value below $-1$, off scale)",
                     fontsize=10)
        ax.set_xticks(x)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    return save(fig, out_dir, f"di_alpha_comparison_{variant}.png", tight=False)


def _bound_figure(plt, data, variant, out_dir: Path) -> str:
    rows = _rows(data, variant, 20)
    x = [r["constrained_states"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.0, 4.4))

    def y(key):
        return [np.nan if r[key] is None else r[key] for r in rows]

    ax.plot(x, y("upper_theorem1"), "o-", color="tab:red",
            label=r"upper bound $V_N^{\tilde N}(x_0)/\alpha$, Theorem 1 ($\delta$ direct)")
    ax.plot(x, y("closed_loop_cost"), "k.-", label=r"closed loop $J_\infty^{N,\tilde N}(x_0)$")
    ax.plot(x, y("value"), "--", color="tab:gray", label=r"$V_N^{\tilde N}(x_0)$")
    ax.set_xlabel(r"number of predicted states constrained in $\mathcal{X}_1$ ($N-\tilde N+1$)")
    ax.set_ylabel("cost (dimensionless)")
    ax.set_title(f"N = 20: estimated and closed-loop cost\n{VARIANTS[variant][0]}", fontsize=10)
    ax.set_xticks(x)
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, out_dir, f"di_bound_comparison_N20_{variant}.png")


def _trajectory_figure(plt, data, out_dir: Path) -> str:
    fig, (a, b) = plt.subplots(1, 2, figsize=(11.0, 4.6))
    styles = {"paper": "tab:blue", "speed-limit": "tab:red"}
    for variant, color in styles.items():
        for r in _rows(data, variant, 20):
            if r["trajectory"] is None:
                continue
            s = np.asarray(r["trajectory"])
            ls = "-" if r["Ntilde"] == 2 else "--"
            label = f"{variant}, Ntilde = {r['Ntilde']} ({r['constrained_states']} states in X1)"
            a.plot(s[:, 0], s[:, 1], ls, color=color, marker=".", ms=3, label=label)
            b.plot(ex.DT * np.arange(len(s)), s[:, 2], ls, color=color, label=label)
    px = np.linspace(-1.0, 0.2, 50)
    a.plot(px, -(5 / 9) * px - 0.5 / 9, color="tab:green", lw=1, label=r"$h_1 = 0$")
    a.plot(px, px + 1.6, color="tab:olive", lw=1, label=r"$h_2 = 0$")
    a.set_xlim(-1.0, 0.15)
    a.set_ylim(-0.15, 0.8)
    a.set_xlabel(r"$p_x$ [m]")
    a.set_ylabel(r"$p_y$ [m]")
    a.set_title("closed-loop positions, N = 20")
    a.legend(fontsize=7.5, loc="lower left")
    b.axhline(VX_LIMIT, color="tab:red", lw=0.8, ls=":", label=f"speed limit vx = {VX_LIMIT} m/s")
    b.set_xlabel("time [s]")
    b.set_ylabel(r"$v_x$ [m/s]")
    b.set_title("x velocity, N = 20")
    b.set_xlim(0, 8)
    b.legend(fontsize=7.5)
    return save(fig, out_dir, "di_trajectories.png")


def figures(data: dict[str, Any], out_dir: Path) -> dict[str, str]:
    plt = pyplot()
    names = {}
    for variant in VARIANTS:
        names[f"alpha_{variant}"] = _alpha_figure(plt, data, variant, out_dir)
        names[f"bound_{variant}"] = _bound_figure(plt, data, variant, out_dir)
    names["trajectories"] = _trajectory_figure(plt, data, out_dir)
    return names


def _table(rows: list[dict[str, Any]]) -> str:
    body = []
    for r in rows:
        p4 = r["prop4"]
        body.append([r["Ntilde"], r["constrained_states"], r["delta"], r["C1"], r["sigma1"],
                     r["sigma2"], r["alpha_theorem1"],
                     fmt(r["alpha_theorem1_prop4"]) if p4["applicable"] else "n/a",
                     fmt(p4["delta"]) if p4["applicable"] else "n/a",
                     r["alpha_lcss"], r["beta_lcss"], r["alpha_rdp"], r["value"],
                     r["closed_loop_cost"], r["upper_theorem1"]])
    return md_table(["Ntilde", "states in X1", "delta", "C1", "sigma1", "sigma2",
                     "alpha Thm 1", "alpha Thm 1 + Prop. 4", "delta Prop. 4", "alpha baseline",
                     "beta", "alpha RDP", "V(x0)", "J", "V/alpha Thm 1"], body)


def report(data, chk, figs, runtime, fast) -> str:
    lines = [
        "# Section VI-B: the double-integrator comparison (a posteriori)",
        "",
        "x = [px, py, vx, vy], u = [ax, ay] in [-2, 2]^2, |vx| + |vy| <= 2 on every predicted "
        "state, the two CBF constraints (gamma = 0.8) on the first N - Ntilde + 1. The paper "
        "gives no sample time or weights: hcmpc uses dt = 0.2, Q = 10 I, R = I. The paper prints "
        "no numbers for this example (only figures), so this report checks its statements. "
        f"Runtime of this run: **{runtime:.1f} s**" + (" (fast mode)" if fast else "") + ".",
        "",
        ("**What the paper's example does with these parameters.** No CBF constraint is active "
        "beyond the first predicted state at any closed-loop step, for any (N, Ntilde): delta = 0 "
        "and J is the same for every Ntilde, so the heterogeneous part of Theorem 1 is not "
        "exercised. Theorem 1 is admissible for every Ntilde. The baseline is negative for most "
        "Ntilde (the check table gives exactly where it is admissible). The speed-limit variant "
        "(vx <= 0.3 in X1, hcmpc's own) makes tail constraints bind, so delta > 0."),
        "",
        ("**Proposition 4.** One-step holding (z_s = x_s, the library default and the quadratic "
        "specialisation) needs zero velocity and is not applicable. With two steps the bridge is "
        "unique (det [AB B] = dt^3) and equals the first two steps of the optimiser of "
        "V_Ntilde(x_s): it exists exactly where x_d^*(1|x_s) stays in X1. We evaluate eq:deltaeq "
        "over the visited switching states; where some x_s has no bridge, Proposition 4 is "
        "reported as not applicable."),
        "",
        "## Checks",
        "",
        check_table(chk),
        "",
    ]
    for variant, (desc, _) in VARIANTS.items():
        lines += [f"## {variant}: {desc}", ""]
        lines += [f"![alpha comparison]({figs[f'alpha_{variant}']})", "",
                  f"![bound comparison]({figs[f'bound_{variant}']})", ""]
        for N in HORIZONS:
            lines += [f"### N = {N}", "", _table(_rows(data, variant, N)), ""]
    lines += [
        "## Trajectories",
        "",
        f"![trajectories]({figs['trajectories']})",
        "",
    ]
    return "\n".join(lines)


def run(out_dir: Path, fast: bool, progress: Progress) -> dict[str, Any]:
    timer = Timer()
    data = compute(fast, progress)
    progress("double-integrator figures", 0.97)
    figs = figures(data, out_dir)
    chk = checks(data)
    return finish("double-integrator", "VI-B (linear)", out_dir, fast, timer, data, figs, [],
                  chk, lambda runtime: report(data, chk, figs, runtime, fast), progress)
