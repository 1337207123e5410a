"""Section VI-B, nonlinear example: the quadrotor, a posteriori, and Table 1.

The paper does not give the mass, inertia, weights or input bounds (see
:mod:`hcmpc.examples.quadrotor` for the values hcmpc uses), so its numbers are
shown for reference only; what we reproduce and check is the structure:
alpha close to 1 and ``V/alpha`` within 0.1 % of ``J`` at ``(17, 2)``; Theorem 1
not admissible at ``(17, 14)`` while the direct RDP alpha is positive; closed-loop
cost non-decreasing and mean solve time non-increasing as fewer states are
constrained (Table 1).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.certificates import certify
from hcmpc.closed_loop import simulate
from hcmpc.controller import HCMPC
from hcmpc.examples import quadrotor as ex
from hcmpc.exceptions import BackendUnavailableError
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
    pyplot,
    save,
)
from hcmpc.solvers import backend_names

N = 17
SAFE_DISTANCE = float(np.sqrt(ex.R_OBS**2 + ex.EPS_OBS))  # ||d||^2 >= r_obs^2 + eps
#: Table 1 of the paper: N - Ntilde -> (max ms, mean ms, J)
PAPER_TABLE = {3: ("96.314", "35.298", "460.501"), 7: ("135.491", "39.717", "458.308"),
               11: ("163.233", "43.003", "458.308"), 15: ("148.353", "46.129", "458.308"),
               None: ("195.672", "47.314", "458.308")}
PAPER_17_2 = {"C1": "122.41", "C2": "1.00", "delta": "0", "sigma1": "0.43", "sigma2": "0.85",
              "alpha_theorem1": "0.9997", "value": "458.3040", "closed_loop_cost": "458.3077",
              "upper_bound": "458.4339", "omega_implicit": "0"}


def _v(cert) -> float | None:
    return None if cert.value is None else float(cert.value)


def _summary(rep) -> dict[str, Any]:
    c, k, b = rep.certificates, rep.constants, rep.bounds
    alpha = c["alpha_theorem1"]
    V, J = b["value"], b.get("closed_loop_cost")
    upper = V / alpha.value if alpha.admissible else None
    return {
        "N": rep.N, "Ntilde": rep.Ntilde, "constrained_states": rep.N - rep.Ntilde + 1,
        "alpha_theorem1": _v(alpha), "alpha_theorem1_admissible": alpha.admissible,
        "alpha_theorem1_reason": alpha.reason or None,
        "alpha_rdp": _v(c["alpha_rdp"]), "omega_rdp": _v(c["omega_rdp"]),
        "alpha_implicit": _v(c["alpha_implicit"]), "omega_implicit": _v(c["omega_implicit"]),
        "C1": k.get("C1"), "C2": k.get("C2"), "delta": k.get("delta"), "sigma1": k.get("sigma1"),
        "sigma2": k.get("sigma2"), "kappa": k.get("kappa"),
        "n_states": rep.n_states, "n_discarded_states": k.get("n_discarded_states"),
        "value": V, "closed_loop_cost": J, "closed_loop_truncated": b.get("closed_loop_truncated"),
        "upper_bound": upper,
        "upper_bound_gap_percent": None if upper is None or not J else 100.0 * (upper - J) / J,
        "notes": list(rep.notes), "elapsed_s": rep.elapsed,
        "certify": rep.to_dict(),
    }


def _configs(fast: bool) -> list[tuple[str, int | None]]:
    if fast:  # the two ends of the HC family only
        return [("HC-MPC", 3), ("HC-MPC", 15)]
    return [("HC-MPC", g) for g in (3, 7, 11, 15)] + [("MPC", None)]


def _problem(gap: int | None):
    return ex.fully_constrained(N) if gap is None else ex.problem(N, N - gap)


def table1_plan(fast: bool) -> dict[str, tuple[int, list[tuple[str, int | None]]]]:
    """Backend -> (runs, controllers) of Table 1.

    The compiled SQP (converged to a KKT tolerance of 1e-10) is the primary backend: every
    controller, ``runs`` runs. fatrop makes one run of every controller; ipopt (the paper's
    solver, about 100 ms a step at tolerance 1e-10) one run of the fully constrained MPC only,
    the reference for the closed-loop cost (one run of all five took 52 s of the 90 s that
    ``hcmpc reproduce all`` may take).
    """
    runs = 1 if fast else 7
    configs = _configs(fast)
    available = backend_names()
    plan: dict[str, tuple[int, list[tuple[str, int | None]]]] = {}
    if "sqp" in available:
        plan["sqp"] = (runs, configs)
    if "fatrop" in available:
        plan["fatrop"] = (1, configs)
    plan["ipopt"] = (1, configs[:1] if fast else [("MPC", None)])
    return plan


def solve_time_table(fast: bool, progress: Progress) -> dict[str, Any]:
    """Table 1: closed loops of ``steps`` steps per controller and backend (:func:`table1_plan`)."""
    steps = 30 if fast else 100
    plan = table1_plan(fast)
    primary = next(iter(plan))
    out: dict[str, Any] = {"runs": plan[primary][0], "primary": primary, "steps": steps,
                           "runs_by_backend": {b: r for b, (r, _) in plan.items()},
                           "controllers_by_backend": {b: [g for _, g in c]
                                                      for b, (_, c) in plan.items()},
                           "backends": {}, "trajectories": {}}
    total = sum(r * len(c) for r, c in plan.values())
    done = 0
    for backend, (runs, configs) in plan.items():
        rows: list[dict[str, Any]] = []
        for label, gap in configs:
            try:
                ctrl = HCMPC(_problem(gap), backend=backend)
            except BackendUnavailableError as err:
                rows.append({"controller": label, "N_minus_Ntilde": gap, "available": False,
                             "reason": str(err)})
                done += runs
                continue
            times, costs, statuses, violations, distances, iters = [], [], [], [], [], []
            for r in range(runs):
                progress(f"Table 1, {backend}, {label} N-Ntilde={gap}, run {r + 1}/{runs}",
                         done / total)
                run = simulate(ctrl, ex.X0, steps)
                done += 1
                times.append(1e3 * run.solve_times)
                iters.append(run.iterations)
                costs.append(run.closed_loop_cost)
                statuses.append(run.status)
                violations.append(run.constraint_violation_max)
                distances.append(float(np.min(ex.obstacle_distance(run.states[1:]))))
                if r == 0 and backend == primary:
                    out["trajectories"][label if gap is None else f"HC-MPC {gap}"] = {
                        "N_minus_Ntilde": gap, "states": run.states,
                        "obstacle_distance": ex.obstacle_distance(run.states),
                        "truncated": run.truncated, "residual_norm": run.residual_norm}
            ms = np.concatenate(times)
            rows.append({
                "controller": label, "N_minus_Ntilde": gap,
                "Ntilde": None if gap is None else N - gap,
                "constrained_states": N if gap is None else gap + 1,
                "available": True, "runs": runs, "steps": steps,
                "max_ms": float(np.max(ms)), "mean_ms": float(np.mean(ms)),
                "median_ms": float(np.median(ms)),
                "mean_ms_without_first_step": float(np.mean(np.concatenate(
                    [t[1:] for t in times]))),
                "mean_iterations": float(np.mean(np.concatenate(iters))),
                "closed_loop_cost": costs[0], "closed_loop_cost_spread": float(np.ptp(costs)),
                "all_completed": all(s == "completed" for s in statuses),
                "max_X1_violation": float(max(violations)),
                "min_obstacle_distance": float(min(distances)),
                "safe": bool(min(distances) >= SAFE_DISTANCE - 1e-6 and max(violations) <= 1e-6),
            })
        out["backends"][backend] = rows
    return out


def compute(fast: bool, progress: Progress) -> dict[str, Any]:
    steps = 15 if fast else 100
    data: dict[str, Any] = {"N": N, "closed_loop_steps": steps,
                            "safe_distance": SAFE_DISTANCE, "backends": backend_names()}
    progress("certificates (17,2)", 0.0)
    q2 = HCMPC(ex.problem(N, 2))
    first = certify(q2, mode="a-posteriori", x0=ex.X0, steps=steps, baseline=False)
    data["cert_17_2"] = _summary(first)
    progress("certificates (17,2), discard reading 'estimate'", 0.05)
    data["cert_17_2_estimate"] = _summary(certify(q2, mode="a-posteriori", x0=ex.X0,
                                                  steps=steps, baseline=False,
                                                  discard="estimate", reuse=first))
    progress("certificates (17,14)", 0.1)
    q14 = HCMPC(ex.problem(N, 14))
    data["cert_17_14"] = _summary(certify(q14, mode="a-posteriori", x0=ex.X0, steps=steps,
                                          baseline=False))
    data["table1"] = solve_time_table(fast, progress.sub(0.3, 0.97))
    return data


# --- paper numbers and checks -----------------------------------------------------------------


def comparisons(data: dict[str, Any]) -> list[Comparison]:
    c = data["cert_17_2"]
    note = "parameters not in the paper (hcmpc's own): not comparable"
    labels = {"C1": "(17,2) C1", "C2": "(17,2) C2", "delta": "(17,2) delta (direct)",
              "sigma1": "(17,2) sigma1", "sigma2": "(17,2) sigma2",
              "alpha_theorem1": "(17,2) alpha, Theorem 1", "value": "(17,2) V(x0)",
              "closed_loop_cost": "(17,2) J_inf(x0)", "upper_bound": "(17,2) V/alpha",
              "omega_implicit": "(17,2) omega, implicit (opt_omega)"}
    rows = [Comparison(f"cert_17_2.{k}", labels[k], c[k], p, note, comparable=False)
            for k, p in PAPER_17_2.items()]
    for row in data["table1"]["backends"][data["table1"].get("primary", "ipopt")]:
        if not row.get("available", False):
            continue
        paper = PAPER_TABLE[row["N_minus_Ntilde"]]
        name = row["controller"] + ("" if row["N_minus_Ntilde"] is None
                                    else f" N-Ntilde={row['N_minus_Ntilde']}")
        for i, (key, what) in enumerate((("max_ms", "max solve time [ms]"),
                                         ("mean_ms", "mean solve time [ms]"),
                                         ("closed_loop_cost", "J_cl"))):
            rows.append(Comparison(f"table1.{name}.{key}", f"Table 1, {name}: {what}", row[key],
                                   paper[i], note + "; different machine and solver build"
                                   if i < 2 else note, comparable=False))
    return rows


def _monotone(values: list[float], increasing: bool, rtol: float = 1e-7) -> bool:
    pairs = itertools.pairwise(values)
    if increasing:
        return all(b >= a - rtol * abs(a) for a, b in pairs)
    return all(b <= a + rtol * abs(a) for a, b in pairs)


def checks(data: dict[str, Any]) -> list[Check]:
    c2, est, c14 = data["cert_17_2"], data["cert_17_2_estimate"], data["cert_17_14"]
    out = []
    a = c2["alpha_theorem1"]
    out.append(Check("alpha_close_to_1", "(17,2): Theorem 1 alpha (delta direct) close to 1",
                     bool(c2["alpha_theorem1_admissible"] and a is not None and a >= 0.999),
                     f"alpha = {fmt(a)} (paper 0.9997); criterion alpha >= 0.999", required=True))
    gap = c2["upper_bound_gap_percent"]
    out.append(Check("upper_within_0.1pct", "(17,2): V/alpha within 0.1 % of J (and above it)",
                     bool(gap is not None and 0.0 <= gap <= 0.1),
                     f"V = {fmt(c2['value'], 10)}, J = {fmt(c2['closed_loop_cost'], 10)}, "
                     f"V/alpha = {fmt(c2['upper_bound'], 10)}: {fmt(gap, 3)} % above J",
                     required=True))
    out.append(Check("omega_zero", "(17,2): implicit omega about 0 (no improvement over V)",
                     bool(c2["omega_implicit"] is not None and abs(c2["omega_implicit"]) < 1e-4),
                     f"omega_implicit = {fmt(c2['omega_implicit'])}"))
    out.append(Check("17_14", "(17,14): Theorem 1 not admissible, direct RDP alpha positive",
                     bool(not c14["alpha_theorem1_admissible"] and (c14["alpha_rdp"] or 0) > 0),
                     f"alpha_theorem1 = {fmt(c14['alpha_theorem1'])} (delta = "
                     f"{fmt(c14['delta'])}), alpha_rdp = {fmt(c14['alpha_rdp'])}"))
    out.append(Check("discard_term", "discard reading 'term' (default) is consistent: "
                     "alpha_theorem1 <= alpha_rdp",
                     bool(c2["alpha_theorem1"] <= c2["alpha_rdp"] + 1e-12),
                     f"{fmt(c2['alpha_theorem1'], 8)} <= {fmt(c2['alpha_rdp'], 8)}", required=True))
    out.append(Check("discard_estimate", "discard reading 'estimate' is inconsistent: "
                     "alpha_theorem1 > alpha_rdp",
                     bool(est["alpha_theorem1"] > est["alpha_rdp"]),
                     f"{fmt(est['alpha_theorem1'], 8)} vs alpha_rdp {fmt(est['alpha_rdp'], 8)} "
                     f"({fmt(est['n_discarded_states'])} of {est['n_states']} states discarded, "
                     f"against {fmt(c2['n_discarded_states'])} with 'term')"))
    costs_by_backend: dict[str, dict[int | None, float]] = {}
    for backend, rows in data["table1"]["backends"].items():
        hc = [r for r in rows if r["controller"] == "HC-MPC" and r.get("available")]
        # ordered from fewest to most constrained states
        hc.sort(key=lambda r: r["N_minus_Ntilde"])
        mpc = [r for r in rows if r["controller"] == "MPC" and r.get("available")]
        seq = hc + mpc
        J = [r["closed_loop_cost"] for r in seq]
        costs_by_backend[backend] = {r["N_minus_Ntilde"]: r["closed_loop_cost"] for r in seq}
        mean = [r["mean_ms"] for r in seq]
        order = ", ".join(str(r["N_minus_Ntilde"] or "MPC") for r in seq)
        out.append(Check(f"table1_cost_{backend}", f"Table 1 ({backend}): closed-loop cost "
                         "non-decreasing as fewer states are constrained",
                         _monotone(J[::-1], increasing=True),
                         f"J for N-Ntilde = {order}: " + ", ".join(fmt(j, 9) for j in J)))
        if len(seq) > 1:
            out.append(Check(f"table1_time_{backend}", f"Table 1 ({backend}): mean solve time "
                             "non-increasing as fewer states are constrained",
                             _monotone(mean[::-1], increasing=False, rtol=0.0),
                             f"mean ms for N-Ntilde = {order}: "
                             + ", ".join(f"{m:.2f}" for m in mean)))
        out.append(Check(f"table1_safe_{backend}", f"Table 1 ({backend}): every trajectory "
                         "satisfies the safety constraints",
                         all(r["safe"] and r["all_completed"] for r in seq),
                         "min obstacle distance " + ", ".join(
                             f"{r['min_obstacle_distance']:.4f}" for r in seq)
                         + f" m (>= {SAFE_DISTANCE:.4f})", required=True))
    ref = costs_by_backend.get("ipopt", {})
    for backend, costs in costs_by_backend.items():
        common = [g for g in costs if g in ref]
        if backend == "ipopt" or not common:
            continue
        rel = max(abs(costs[g] - ref[g]) / abs(ref[g]) for g in common)
        tol = 1e-6 if backend == "fatrop" else 1e-7  # fatrop stops at its tol = 1e-6
        out.append(Check(f"table1_cost_vs_ipopt_{backend}", f"Table 1 ({backend}): closed-loop "
                         f"cost equal to ipopt's (tol 1e-10) within {tol:g} relative",
                         rel <= tol, f"largest relative difference {rel:.1e} over N-Ntilde = "
                         + ", ".join(str(g or "MPC") for g in common), required=True))
    return out


# --- figures and report -----------------------------------------------------------------------


def figures(data: dict[str, Any], out_dir: Path) -> dict[str, str]:
    plt = pyplot()
    trajs = data["table1"]["trajectories"]
    styles = {"HC-MPC 15": ("tab:blue", "-"), "HC-MPC 11": ("tab:green", "-"),
              "HC-MPC 7": ("tab:olive", "-"), "HC-MPC 3": ("tab:red", "--"),
              "MPC": ("k", ":")}
    names = {}
    fig = plt.figure(figsize=(12.0, 6.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    r = SAFE_DISTANCE
    c = ex.OBSTACLE
    # keep-out sphere above the ground only (altitude -z >= 0 is itself a constraint)
    v_max = float(np.arccos(np.clip(c[2] / r, -1.0, 1.0)))
    u, v = np.mgrid[0:2 * np.pi:36j, 0:v_max:12j]
    ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                      -c[2] + r * np.cos(v), color="tab:orange", alpha=0.35, linewidth=0.6)
    ax.plot([], [], color="tab:orange", lw=1.5, alpha=0.6,
            label=r"keep-out sphere around UAV$_2$, radius $\sqrt{0.35}$ m")
    gx, gy = np.meshgrid(np.linspace(-0.3, 1.3, 2), np.linspace(0.0, 2.3, 2))
    ax.plot_surface(gx, gy, np.zeros_like(gx), color="tab:brown", alpha=0.12)
    ax.plot([], [], color="tab:brown", lw=6, alpha=0.3, label="ground plane (z = 0)")
    phi = np.linspace(0, 2 * np.pi, 200)
    top.fill(c[0] + r * np.cos(phi), c[1] + r * np.sin(phi), color="tab:orange", alpha=0.25,
             label=r"keep-out sphere (projection), radius $\sqrt{0.35}$ m")
    for label, t in trajs.items():
        st = np.asarray(t["states"])
        color, ls = styles.get(label, ("tab:gray", "-"))
        gap = t["N_minus_Ntilde"]
        legend = "MPC (X on all 17 states)" if gap is None else \
            f"HC-MPC, N-Ntilde = {gap} ({gap + 1} states in X)"
        ax.plot(st[:, 0], st[:, 1], -st[:, 2], ls, color=color, lw=1.8, label=legend)
        top.plot(st[:, 0], st[:, 1], ls, color=color, lw=1.6, marker=".", ms=4, label=legend)
    s0 = ex.X0
    for a, pts in ((ax, ([s0[0]], [s0[1]], [-s0[2]])), (top, ([s0[0]], [s0[1]]))):
        a.scatter(*pts, color="tab:green", s=40, marker="o", label="start [1, 2, -1]")
    ax.scatter([0], [0], [0], color="k", s=40, marker="x", label="target (origin)")
    top.scatter([0], [0], color="k", s=40, marker="x", label="target (origin)")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("altitude -z [m]")
    ax.set_title("3-D view (NED frame, altitude = -z)")
    ax.view_init(elev=28, azim=-125)
    top.set_aspect("equal")
    top.set_xlabel("x (north) [m]")
    top.set_ylabel("y (east) [m]")
    top.set_title("top view (the path passes over UAV$_2$)")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8.5, frameon=False)
    fig.tight_layout(rect=(0.0, 0.12, 1.0, 0.93))
    fig.suptitle(f"Quadrotor closed loops, N = {N}: landing at the origin around UAV$_2$")
    names["trajectory"] = save(fig, out_dir, "quadrotor_trajectory_3d.png", tight=False)

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for label, t in trajs.items():
        d = np.asarray(t["obstacle_distance"])
        color, ls = styles.get(label, ("tab:gray", "-"))
        gap = t["N_minus_Ntilde"]
        legend = "MPC" if gap is None else f"HC-MPC, N-Ntilde = {gap}"
        ax.plot(ex.SAMPLE_TIME * np.arange(d.size), d, ls, color=color, label=legend)
    ax.axhline(SAFE_DISTANCE, color="tab:orange", lw=1.5,
               label=r"$\sqrt{r_{obs}^2+\epsilon}=\sqrt{0.35}$ m")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"distance to UAV$_2$ $\|d_{1,2}\|_2$ [m]")
    ax.set_title("Distance to the obstacle along the closed loop\n"
                 "(the curves coincide except N-Ntilde = 3 around t = 3 s)", fontsize=10)
    ax.set_xlim(0, min(12.0, ex.SAMPLE_TIME * (len(next(iter(trajs.values()))["states"]) - 1)))
    ax.legend(loc="center right")
    names["distance"] = save(fig, out_dir, "quadrotor_obstacle_distance.png")
    return names


def _cert_table(data: dict[str, Any]) -> str:
    cols = [("cert_17_2", "(17,2), discard 'term' (default)"),
            ("cert_17_2_estimate", "(17,2), discard 'estimate'"),
            ("cert_17_14", "(17,14), discard 'term'")]
    keys = [("C1", "C1"), ("C2", "C2"), ("delta", "delta (direct)"), ("sigma1", "sigma1"),
            ("sigma2", "sigma2"), ("alpha_theorem1", "alpha, Theorem 1"),
            ("alpha_rdp", "alpha, direct RDP (eq:dyn_prog)"), ("alpha_implicit", "alpha, implicit"),
            ("omega_implicit", "omega, implicit"), ("omega_rdp", "omega, direct RDP"),
            ("value", "V(x0)"), ("closed_loop_cost", "J_inf(x0)"), ("upper_bound", "V/alpha"),
            ("upper_bound_gap_percent", "V/alpha above J [%]"),
            ("n_states", "closed-loop states examined"),
            ("n_discarded_states", "states discarded (denominators < 1e-5)")]
    rows = [[label] + [fmt(data[c][k], 8) for c, _ in cols] for k, label in keys]
    return md_table(["quantity"] + [t for _, t in cols], rows)


def _time_table(data: dict[str, Any]) -> str:
    rows = []
    for backend, brows in data["table1"]["backends"].items():
        for r in brows:
            gap = r["N_minus_Ntilde"]
            paper = PAPER_TABLE[gap]
            if not r.get("available"):
                rows.append([backend, r["controller"], fmt(gap) if gap else "-", "-", "-", "-",
                             "-", "-", " / ".join(paper), r["reason"]])
                continue
            rows.append([backend, r["controller"], fmt(gap) if gap else "-",
                         r["constrained_states"], f"{r['max_ms']:.3f}", f"{r['mean_ms']:.3f}",
                         f"{r['mean_ms_without_first_step']:.3f}", f"{r['closed_loop_cost']:.6f}",
                         " / ".join(paper), "safe" if r["safe"] else "**unsafe**"])
    return md_table(["backend", "controller", "N-Ntilde", "states in X", "max [ms]", "mean [ms]",
                     "mean w/o 1st step [ms]", "J_cl", "paper max / mean / J", "safety"], rows)


def report(data, rows, chk, figs, runtime, fast) -> str:
    t = data["table1"]
    lines = [
        "# Section VI-B: the nonlinear quadrotor example (a posteriori) and Table 1",
        "",
        f"N = {N}, closed loop of {data['closed_loop_steps']} steps from "
        "x_init = [1, 2, -1, 0...]. "
        "Mass, inertia, weights and input bounds are not in the paper; hcmpc's values are in "
        "`hcmpc.examples.quadrotor`. The paper's numbers are therefore **not comparable**; the "
        "structural checks below are what this example reproduces. "
        f"Runtime of this run: **{runtime:.1f} s**" + (" (fast mode)" if fast else "") + ".",
        "",
        "## Structural checks",
        "",
        check_table(chk),
        "",
        "## Certificates along the closed loop",
        "",
        _cert_table(data),
        "",
        ("The pointwise estimates whose denominators fall below 1e-5 are discarded. Reading "
        "'term' drops only the small terms of the minimum defining sigma1(x_j); reading "
        "'estimate' drops a state's whole sigma1/C1 estimate as soon as any of its lambda_n is "
        "small, which skips the states that bind alpha and yields an alpha_theorem1 above the "
        "directly verified alpha_rdp - an inconsistent certificate. hcmpc uses 'term'."),
        "",
        "## Table 1: solve times",
        "",
        f"{t['steps']} steps per controller; runs: "
        + ", ".join(f"{b} {n}" for b, n in t.get("runs_by_backend", {"ipopt": t["runs"]}).items())
        + ". Backends: sqp (compiled Gauss-Newton SQP, KKT tolerance 1e-10; the primary "
        "backend, every controller)" + (", fatrop (every controller, one run)" if "fatrop"
                                        in t["backends"] else "; fatrop is not registered in "
                                        "this build, so there are no fatrop columns")
        + " and ipopt (the paper's solver and hcmpc's default for NLPs, tolerance 1e-10; "
        "the fully constrained MPC only, as the reference closed-loop cost: its 100 ms a step "
        "would make it half of `hcmpc reproduce all`). Solve times are the backend's "
        "wall time per step, measured on this machine.",
        "",
        _time_table(data),
        "",
        "## Paper numbers (for reference; parameters differ)",
        "",
        comparison_table(rows),
        "",
        "## Figures",
        "",
        f"![3-D trajectories]({figs['trajectory']})",
        "",
        f"![obstacle distance]({figs['distance']})",
        "",
    ]
    return "\n".join(lines)


def run(out_dir: Path, fast: bool, progress: Progress) -> dict[str, Any]:
    timer = Timer()
    data = compute(fast, progress)
    progress("quadrotor figures", 0.98)
    figs = figures(data, out_dir)
    rows = comparisons(data)
    chk = checks(data)
    return finish("quadrotor", "VI-B (nonlinear)", out_dir, fast, timer, data, figs, rows, chk,
                  lambda runtime: report(data, rows, chk, figs, runtime, fast), progress)
