"""Figures on request: closed loops, certificate ratios over ``X1``, benchmark timings.

Each function returns a :class:`matplotlib.figure.Figure` (on the
non-interactive Agg canvas: nothing is shown, no display is needed);
:func:`save_figure` writes one atomically (:func:`hcmpc._io.atomic_path`), so
an interrupted write leaves no truncated image. The CLI's ``--plot FILE``
flags use them (``hcmpc simulate``, ``hcmpc certify``, ``hcmpc bench``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc._io import atomic_path
from hcmpc.exceptions import ConfigError

__all__ = ["bench_figure", "bounds_of", "certificate_ratio_figure",
           "certificate_trajectory_figure", "closed_loop_figure", "polygon_of", "save_figure"]


def _figure(rows: int, cols: int = 1, height: float = 2.4, width: float = 7.0) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def save_figure(fig: Any, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically; the format follows the suffix (default PNG)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format=fmt)
    return path


def bounds_of(constraint: Any, dim: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-coordinate bounds of a polyhedral set (its bounding box), or None.

    A :class:`~hcmpc.sets.Box` gives its bounds; a polytope or an intersection
    with polyhedral parts gives its bounding box (two LPs per coordinate).
    Other sets (keep-out balls, nonlinear constraints) have no box to draw.
    """
    from hcmpc.sets import Box, Polytope
    from hcmpc.sets.nonlinear import Intersection

    if constraint is None:
        return None
    if isinstance(constraint, Box):
        return np.asarray(constraint.lower, float), np.asarray(constraint.upper, float)
    parts = constraint.parts if isinstance(constraint, Intersection) else (constraint,)
    rows = [(p.H, p.h) for p in parts if isinstance(p, Polytope)]
    boxes = [p for p in parts if isinstance(p, Box)]
    if not rows and not boxes:
        return None
    lo, hi = np.full(dim, -np.inf), np.full(dim, np.inf)
    for box in boxes:
        lo, hi = np.maximum(lo, box.lower), np.minimum(hi, box.upper)
    if rows:
        from scipy.optimize import linprog

        H = np.vstack([r[0] for r in rows])
        h = np.concatenate([r[1] for r in rows])
        limits = [(a if np.isfinite(a) else None, b if np.isfinite(b) else None)
                  for a, b in zip(lo, hi)]
        for i in range(dim):
            for sign in (1.0, -1.0):
                c = np.zeros(dim)
                c[i] = sign
                res = linprog(c, A_ub=H, b_ub=h, bounds=limits, method="highs")
                if res.status == 0:
                    if sign > 0:
                        lo[i] = max(lo[i], float(res.fun))
                    else:
                        hi[i] = min(hi[i], -float(res.fun))
    return lo, hi


def polygon_of(constraint: Any) -> np.ndarray | None:
    """The vertices of a bounded 2-D polyhedral set in boundary order (None: no polygon)."""
    from hcmpc.sets import _polyhedra as poly

    rows = poly.polyhedral_rows(constraint) if constraint is not None else None
    if rows is None or rows[0].shape[1] != 2 or not poly.is_bounded(*rows):
        return None
    verts = poly.vertices(*rows)
    if verts.shape[0] < 3:
        return None
    centre = verts.mean(axis=0)
    return verts[np.argsort(np.arctan2(verts[:, 1] - centre[1], verts[:, 0] - centre[0]))]


def _names(names: Any, n: int, symbol: str) -> list[str]:
    """``names`` (e.g. ``[model] states``), else ``x[0]``, ``x[1]``, ..."""
    return list(names) if names is not None and len(names) == n else \
        [f"{symbol}[{i}]" for i in range(n)]


def _measured(result: Any) -> np.ndarray | None:
    """The measured states when they differ from the true ones (``None``: exact measurement)."""
    measured = getattr(result, "measured_states", None)
    if measured is None or measured.shape != result.states.shape or \
            np.array_equal(measured, result.states):
        return None
    return measured


def _phase(ax: Any, result: Any, problem: Any, names: list[str]) -> None:
    """The 2-D state trajectory over the polygons of ``X2`` and ``X1``."""
    for key, label, alpha in (("X2", "X2 (tail)", 0.10), ("X1", "X1 (near term)", 0.25)):
        poly = polygon_of(getattr(problem, key, None))
        if poly is not None:
            ax.fill(poly[:, 0], poly[:, 1], color="tab:green", alpha=alpha, lw=1,
                    label=f"{label}, polygon")
    measured = _measured(result)
    ax.plot(result.states[:, 0], result.states[:, 1], color="tab:blue", lw=1.6,
            label="closed loop" if measured is None else "closed loop (true state)")
    ax.plot(result.states[:1, 0], result.states[:1, 1], "o", color="tab:blue", label="x0")
    if measured is not None:
        ax.plot(measured[:, 0], measured[:, 1], ".", color="tab:red", ms=3,
                label="measured state (what the controller read)")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])


def _band(ax: Any, bounds: tuple[np.ndarray, np.ndarray] | None, i: int, label: str,
          alpha: float) -> None:
    if bounds is None:
        return
    lo, hi = bounds[0][i], bounds[1][i]
    if np.isfinite(lo) and np.isfinite(hi):
        ax.axhspan(lo, hi, color="tab:green", alpha=alpha, lw=0, label=label)
    else:
        for value in (lo, hi):
            if np.isfinite(value):
                ax.axhline(value, color="tab:green", alpha=min(1.0, 4 * alpha), lw=1,
                           label=label)


def closed_loop_figure(result: Any, problem: Any = None, prediction: Any = None,
                       title: str = "", max_states: int = 6, state_names: Any = None,
                       input_names: Any = None) -> Any:
    """States and inputs of a closed loop, with the ``X1``/``X2`` bands and the tail.

    The true states are drawn as a line; where the controller read noisy
    measurements (``[measurement]``) they are drawn as dots beside them. For two states a phase-plane panel shows the trajectory over the polygons
    of ``X1`` and ``X2``; the input panel draws the limits of ``U``.

    Parameters
    ----------
    result : ClosedLoopResult
        What :func:`hcmpc.simulate` returned (its ``times`` are the x axis).
    problem : HCMPCProblem, optional
        For the bands of ``X1`` and ``X2`` (per-coordinate bounds of their
        polyhedral parts) and the horizons.
    prediction : Solution, optional
        The open-loop solution at ``x0``, drawn dashed, with a vertical line
        where its tail starts: ``x_{N-Ntilde+2}`` onwards holds ``X2`` only.
    title : str
    max_states : int
        At most this many state panels (the first ones).
    state_names, input_names : sequence of str, optional
        Axis labels (a config's ``[model] states`` and ``inputs``; default
        ``x[i]``, ``u[j]``).
    """
    states, inputs = result.states, result.inputs
    times = result.times
    measured = _measured(result)
    nx = min(states.shape[1], max_states)
    xs = _names(state_names, states.shape[1], "x")
    us = _names(input_names, inputs.shape[1], "u")
    phase = problem is not None and states.shape[1] == 2
    fig, axes = _figure(nx + 1 + phase)
    dt = result.dt if result.dt is not None else 1.0
    X1 = bounds_of(getattr(problem, "X1", None), states.shape[1]) if problem is not None else None
    X2 = bounds_of(getattr(problem, "X2", None), states.shape[1]) if problem is not None else None
    boxy = {k: type(getattr(problem, k, None)).__name__ == "Box" for k in ("X1", "X2")}
    for i in range(nx):
        ax = axes[i, 0]
        _band(ax, X2, i, "X2 (tail)" + ("" if boxy["X2"] else " bounding box"), 0.08)
        _band(ax, X1, i, "X1 (near term)" + ("" if boxy["X1"] else " bounding box"), 0.18)
        ax.plot(times, states[:, i], color="tab:blue", lw=1.6,
                label="closed loop" if measured is None else "closed loop (true state)")
        if measured is not None:
            ax.plot(times, measured[:, i], ".", color="tab:red", ms=3,
                    label="measured state (what the controller read)")
        if prediction is not None:
            k = np.arange(prediction.states.shape[0]) * dt
            ax.plot(k, prediction.states[:, i], "--", color="tab:orange", lw=1.2,
                    label="prediction at x0")
        ax.set_ylabel(xs[i])
    if problem is not None and getattr(problem, "Ntilde", None) is not None:
        start = (problem.N - problem.Ntilde + 2) * dt
        for i in range(nx):
            axes[i, 0].axvline(start, color="0.4", ls=":", lw=1.2,
                               label=f"tail starts (x_{problem.N - problem.Ntilde + 2})")
    ax = axes[nx, 0]
    U = bounds_of(getattr(problem, "inputs", None), inputs.shape[1]) if problem is not None \
        else None
    for j in range(inputs.shape[1]):
        ax.step(times[:-1], inputs[:, j], where="post", lw=1.4, color=f"C{(j + 3) % 10}",
                label=us[j])
        for limit in ([] if U is None else (U[0][j], U[1][j])):
            if np.isfinite(limit):
                ax.axhline(limit, color=f"C{(j + 3) % 10}", ls="--", lw=1,
                           label="input limits (U)")
    ax.set_ylabel("input")
    ax.set_xlabel("time [s]" if result.dt is not None else "step")
    if phase:
        _phase(axes[nx + 1, 0], result, problem, xs)
    handles: dict[str, Any] = {}
    for row in axes[:, 0]:
        for handle, label in zip(*row.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.legend(list(handles.values()), list(handles), loc="outside upper center",
               ncols=min(len(handles), 4), fontsize=8)
    if title:
        axes[0, 0].set_title(title, fontsize=10)
    return fig


def certificate_ratio_figure(mpc: Any, report: Any = None, name: str = "alpha_implicit",
                             points: int | None = None, threshold: float = 1e-5,
                             state_names: Any = None) -> Any:
    """The pointwise certificate over ``X1`` (1-D or 2-D), the worst state marked.

    Evaluates ``alpha(x) = 1 - num(x)/den(x)`` of Lemma 3 (``implicit_alpha``)
    or ``omega(x) = num/den`` of Lemma 5 (``implicit_omega``) at a grid of
    ``X1``'s bounding box (points outside ``X1`` and denominators below
    ``threshold`` are left blank; ``points`` per coordinate, default 201 in
    1-D and 31 in 2-D) with
    :func:`hcmpc.certificates.decompose`. The certificate is the infimum
    (alpha) or supremum (omega) of this function over ``X1``; the report's
    ``witness_state`` is marked when given, else the grid's extreme.

    Raises
    ------
    ConfigError
        ``nx > 2`` or an ``X1`` without polyhedral bounds.
    """
    from hcmpc.certificates import decompose, ratio_set

    problem = mpc.problem
    nx = problem.nx
    if nx > 2:
        raise ConfigError("--plot", f"the certificate figure is drawn for 1-D and 2-D models; "
                                    f"this one has nx = {nx}")
    box = bounds_of(problem.X1, nx)
    if box is None or not (np.all(np.isfinite(box[0])) and np.all(np.isfinite(box[1]))):
        raise ConfigError("--plot", "the certificate figure needs a bounded polyhedral X1")
    key = {"alpha_implicit": "implicit_alpha", "omega_implicit": "implicit_omega"}.get(name)
    if key is None:
        raise ConfigError("--plot", f"expected alpha_implicit or omega_implicit, got {name!r}")
    ratio = ratio_set(problem.N, problem.Ntilde, baseline=False)[key]
    points = points if points is not None else (201 if nx == 1 else 31)
    axes_pts = [np.linspace(box[0][i], box[1][i], points) for i in range(nx)]
    grid = np.stack(np.meshgrid(*axes_pts, indexing="ij"), axis=-1).reshape(-1, nx)
    values = np.full(grid.shape[0], np.nan)
    for k, x in enumerate(grid):
        if not problem.X1.contains(x):
            continue
        out = decompose(mpc, x).ratio(ratio)
        if out is None or out[1] <= threshold:
            continue
        values[k] = 1.0 - out[0] / out[1] if key == "implicit_alpha" else out[0] / out[1]
    worst = None
    cert = report[name] if report is not None else None
    if cert is not None and getattr(cert, "witness_state", None) is not None:
        worst = np.asarray(cert.witness_state, float).reshape(-1)
    elif np.any(np.isfinite(values)):
        pick = np.nanargmin if key == "implicit_alpha" else np.nanargmax
        worst = grid[int(pick(values))]
    symbol = "alpha(x)" if key == "implicit_alpha" else "omega(x)"
    fig, axes = _figure(1, height=4.0)
    ax = axes[0, 0]
    if nx == 1:
        ax.plot(grid[:, 0], values, color="tab:blue", lw=1.6, label=symbol)
        if worst is not None:
            at = decompose(mpc, worst).ratio(ratio)
            y = None if at is None or at[1] <= threshold else (
                1.0 - at[0] / at[1] if key == "implicit_alpha" else at[0] / at[1])
            ax.plot([worst[0]], [y if y is not None else np.nanmin(values)], "rv", ms=8,
                    label=f"worst state x = {worst[0]:.4g}")
        ax.set_xlabel("x")
        ax.set_ylabel(symbol)
    else:
        _ratio_map(fig, ax, problem, axes_pts, values.reshape(points, points).T, worst, symbol,
                   _names(state_names, 2, "x"))
    value = getattr(cert, "value", None)
    ax.set_title(f"{name} over X1 (N = {problem.N}, Ntilde = {problem.Ntilde})"
                 + (f": {value:.6g}" if value is not None else ""), fontsize=10)
    ax.legend(fontsize=8)
    return fig


#: the a posteriori alphas drawn along the closed loop: certificate, ratio, its pointwise value
TRAJECTORY_ALPHAS = (
    ("alpha_rdp", "rdp", "eq:dyn_prog", lambda num, den: num / den),
    ("alpha_implicit", "implicit_alpha", "opt_alpha", lambda num, den: 1.0 - num / den),
)


def certificate_trajectory_figure(report: Any, threshold: float | None = None) -> Any:
    """An a posteriori report's pointwise alphas along its closed loop, and the certified ones.

    At each closed-loop state ``x_k`` the certificate was read from: the RDP
    ratio ``(V(x_k) - V(x_{k+1})) / l(x_k, u_k)`` (eq:dyn_prog) and Lemma 3's
    ``1 - num(x_k)/den(x_k)`` (opt_alpha), from the report's own decompositions
    (nothing is solved again); each certified alpha, the smallest over the
    trajectory, is a dashed line (what ``J <= V(x0)/alpha`` uses). Denominators
    below ``threshold`` (default: the report's) are left out, as the
    certificate leaves them out.

    Raises
    ------
    HCMPCError
        The report holds no closed loop to draw (not an a posteriori report, or
        one read back without its decompositions).
    """
    from hcmpc.certificates import ratio_set
    from hcmpc.exceptions import HCMPCError

    decs = list(getattr(report, "decompositions", None) or [])
    if report.mode != "a-posteriori" or not decs:
        raise HCMPCError("the trajectory figure needs an a posteriori report with its closed "
                         "loop (hcmpc certify --mode a-posteriori)")
    if threshold is None:
        threshold = float((report.options or {}).get("threshold", 1e-5))
    ratios = ratio_set(report.N, report.Ntilde, baseline=False)
    fig, axes = _figure(1, height=4.0)
    ax = axes[0, 0]
    steps = np.arange(len(decs))
    for (name, key, label, pointwise), colour in zip(TRAJECTORY_ALPHAS, ("tab:blue", "tab:green"),
                                                     strict=True):
        values = np.full(len(decs), np.nan)
        for k, dec in enumerate(decs):
            out = dec.ratio(ratios[key])
            if out is not None and out[1] > threshold:
                values[k] = pointwise(*out)
        ax.plot(steps, values, ".-", color=colour, lw=1.2, ms=3,
                label=f"{name}(x_k) ({label})")
        cert = report.certificates.get(name)
        if cert is not None and cert.value is not None and np.isfinite(cert.value):
            ax.axhline(cert.value, color=colour, ls="--", lw=1.0,
                       label=f"{name} = {cert.value:.6g} ({cert.status})")
    ax.set_xlabel("closed-loop step k")
    ax.set_ylabel("alpha(x_k)")
    ax.set_title(f"a posteriori alpha along the closed loop (N = {report.N}, Ntilde = "
                 f"{report.Ntilde}, {len(decs)} states); J <= V(x0)/alpha", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _ratio_map(fig: Any, ax: Any, problem: Any, axes_pts: list, Z: np.ndarray,
               worst: np.ndarray | None, symbol: str, names: list[str]) -> None:
    """The 2-D certificate map: values, the ``X1`` polygon and the worst state."""
    mesh = ax.pcolormesh(axes_pts[0], axes_pts[1], Z, shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=symbol)
    outline = polygon_of(problem.X1)
    if outline is not None:
        ax.fill(outline[:, 0], outline[:, 1], fill=False, edgecolor="k", lw=1.2,
                label="X1 (polygon)")
    if worst is not None:
        ax.plot([worst[0]], [worst[1]], "r*", ms=12,
                label=f"worst state ({worst[0]:.3g}, {worst[1]:.3g})")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])


def bench_figure(result: Mapping[str, Any]) -> Any:
    """Median step time (with max as a whisker) per method and variant of ``hcmpc bench``."""
    rows = result.get("results") or {}
    labels = list(result.get("variants") or {"": {}})
    fig, axes = _figure(len(labels), height=max(2.0, 0.35 * len(rows) + 1.0))
    for ax, label in zip(axes[:, 0], labels):
        names, med, top = [], [], []
        for row, res in rows.items():
            m = res.get("variants", {}).get(label, res) if len(labels) > 1 else res
            if m.get("median_ms") is None:
                continue
            names.append(row)
            med.append(m["median_ms"])
            top.append(m.get("max_ms") or m["median_ms"])
        y = np.arange(len(names))
        ax.barh(y, med, color="tab:blue", alpha=0.8, label="median (bar)")
        ax.errorbar(med, y, xerr=[np.zeros(len(med)), np.subtract(top, med)], fmt="none",
                    ecolor="0.3", capsize=3, label="max (whisker)")
        ax.set_yticks(y, names, fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("step time [ms]")
        ax.set_title(f"{result.get('benchmark', '')} {label}".strip(), fontsize=10)
        ax.invert_yaxis()
        if names:
            ax.legend(fontsize=8, loc="lower right")
    return fig
