"""Sampled estimates of the a priori extremes (``method="estimate"``): never a guarantee.

For models the exact and global methods do not cover (nonlinear dynamics,
non-polyhedral sets), the extremes over ``X1`` are estimated from

* ``M`` i.i.d. uniform samples of ``X1`` (rejection sampling from a bounding box);
* the vertices of ``X1``'s polyhedral part and points on its edges and faces
  (where the extremes of these problems tend to sit: the optimisers ride the
  constraints there);
* a local refinement of the worst points that stays inside the sets
  (COBYLA with ``X1``'s polyhedral rows as constraints, not a penalty; points
  outside the rest of ``X1`` are rejected), at most ``samples`` evaluations in all.

Meaning: the reported value is at least as extreme as the worst of the ``M``
i.i.d. samples, so with confidence ``1 - (1 - eps)^M`` the states of ``X1``
whose ratio is worse than it have (normalised) measure at most ``eps``
(``eps = 1 - (1 - confidence)^(1/M)``). Nothing is proven; certificates built
on it are labelled ``estimate``.
"""

from __future__ import annotations

import itertools

import numpy as np

from hcmpc.certificates.evidence.decomposition import decompose
from hcmpc.certificates.evidence.evidence import Evidence, Progress, over_points, record
from hcmpc.certificates.formulas.ratios import Ratio, sides
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope

#: ratios refined by local search (the ones the main certificates read)
REFINED = ("rdp", "implicit_alpha", "implicit_omega", "delta", "kappa")


def measure_epsilon(samples: int, confidence: float) -> float:
    """``eps`` with ``1 - (1 - eps)^M = confidence``."""
    return 1.0 - (1.0 - confidence) ** (1.0 / samples)


def statement(samples: int, confidence: float, extra: int) -> str:
    eps = measure_epsilon(samples, confidence)
    return (f"estimate from {samples} i.i.d. uniform samples of X1 (plus {extra} vertex/edge/face "
            f"points and local refinement): with confidence {confidence:g}, the states of X1 "
            f"whose ratio is worse than the reported value have measure at most {eps:.3g} of X1; "
            "not a guarantee")


def polyhedral_part(X1: Constraint) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``H x <= h`` of the single-state polyhedral parts of ``X1`` (may be empty)."""
    parts = X1.parts if isinstance(X1, Intersection) else (X1,)
    rows = [p.affine_rows() for p in parts if isinstance(p, (Box, Polytope))]
    stacked = AffineRows.stack(rows, X1.dim)
    return stacked.E, stacked.e


def bounding_box(H: np.ndarray, h: np.ndarray, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """Smallest box containing ``H x <= h`` (2 nx LPs); ConfigError when unbounded."""
    from scipy.optimize import linprog
    lower, upper = np.full(nx, -np.inf), np.full(nx, np.inf)
    if H.shape[0]:
        for i in range(nx):
            for sign in (1.0, -1.0):
                c = np.zeros(nx)
                c[i] = -sign
                res = linprog(c, A_ub=H, b_ub=h, bounds=(None, None), method="highs")
                if res.status == 0:
                    if sign > 0:
                        upper[i] = -res.fun
                    else:
                        lower[i] = res.fun
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ConfigError("sets.X1", "a priori certification needs a bounded X1 (a statement "
                          "uniform over X1): bound every state with a box or polytope part, or "
                          "use --mode a-posteriori")
    return lower, upper


def sample_states(X1: Constraint, n_samples: int, seed: int = 0,
                  max_draws: int = 1_000_000) -> np.ndarray:
    """``n_samples`` i.i.d. uniform points of ``X1`` (rejection from its bounding box)."""
    H, h = polyhedral_part(X1)
    lower, upper = bounding_box(H, h, X1.dim)
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    drawn = 0
    while len(out) < n_samples:
        batch = rng.uniform(lower, upper, size=(max(64, 2 * n_samples), X1.dim))
        drawn += batch.shape[0]
        out += [x for x in batch if X1.contains(x)]
        if drawn > max_draws and not out:
            raise ConfigError("sets.X1", f"no sample of {drawn} drawn from X1's bounding box lies "
                              "in X1 (X1 has a tiny or empty interior)")
    return np.array(out[:n_samples])


def boundary_points(X1: Constraint, limit: int = 512) -> np.ndarray:
    """Vertices, edge midpoints and face centres of a box ``X1`` (or of its polyhedral part)."""
    H, h = polyhedral_part(X1)
    lower, upper = bounding_box(H, h, X1.dim)
    nx = X1.dim
    points = []
    # every point of {lo, mid, hi}^nx except the centre: vertices, edge midpoints, face centres
    for choice in itertools.product((0, 1, 2), repeat=nx):
        if all(c == 1 for c in choice):
            continue
        points.append([(lower, 0.5 * (lower + upper), upper)[c][i] for i, c in enumerate(choice)])
        if len(points) >= limit:
            break
    pts = np.array(points)
    return np.array([p for p in pts if X1.contains(p)]).reshape(-1, nx)


def estimate_extremes(mpc: HCMPC, ratios: dict[str, Ratio], *, samples: int, confidence: float,
                      threshold: float, seed: int = 0, refine_starts: int = 1,
                      progress: Progress | None = None) -> Evidence:
    """Sampled extremes over ``X1`` (see the module docstring for their meaning)."""
    X1 = mpc.problem.X1
    iid = sample_states(X1, samples, seed)
    extra = boundary_points(X1)
    states = np.vstack([iid, extra]) if extra.size else iid
    states = np.array([x for x in states if np.linalg.norm(x) > 1e-12])
    ev, decs = over_points(mpc, states, ratios, threshold, method="estimate", progress=progress)
    H, h = polyhedral_part(X1)
    constraints = [{"type": "ineq", "fun": lambda x: h - H @ x}] if H.size else []
    refined = 0
    per_search = 5 * (X1.dim + 1)
    for name in (n for n in REFINED if n in ratios):
        ratio = ratios[name]
        for direction in sides(name):
            sign = 1.0 if direction == "inf" else -1.0
            scored = []
            for d in decs:
                pair = d.ratio(ratio)
                if pair is not None and abs(pair[1]) > threshold and pair[1] != 0.0:
                    scored.append((sign * pair[0] / pair[1], d.x))
            for _, start in sorted(scored, key=lambda s: s[0])[:refine_starts]:
                if refined + per_search > samples:
                    break
                refined += _refine(mpc, ev, ratios, name, sign, start, constraints, threshold,
                                   per_search)
    ev.statement = statement(samples, confidence, int(extra.shape[0]))
    ev.details = {"samples": samples, "confidence": confidence,
                  "epsilon_measure": measure_epsilon(samples, confidence),
                  "boundary_points": int(extra.shape[0]), "refined_evaluations": refined}
    return ev


def _refine(mpc: HCMPC, ev: Evidence, ratios: dict[str, Ratio], name: str, sign: float,
            start: np.ndarray, constraints: list, threshold: float, iters: int) -> int:
    """Local search from ``start`` inside ``X1``; every point it evaluates is recorded."""
    from scipy.optimize import minimize
    X1 = mpc.problem.X1
    count = 0

    def objective(x: np.ndarray) -> float:
        nonlocal count
        if not X1.contains(x, tol=1e-9):
            return 1e30  # outside X1: rejected (COBYLA needs finite values)
        try:
            d = decompose(mpc, x)
        except HCMPCError:
            return 1e30
        count += 1
        record(ev, ratios, d, threshold)
        ev.failures.extend(d.failures)
        pair = d.ratio(ratios[name])
        if pair is None or abs(pair[1]) <= threshold or pair[1] == 0.0:
            return 1e30
        return sign * pair[0] / pair[1]

    try:
        minimize(objective, start, method="COBYLA", constraints=constraints,
                 options={"maxiter": iters, "rhobeg": 0.05 * (1.0 + float(np.max(np.abs(start))))})
    except (ValueError, ArithmeticError):
        pass  # a non-finite objective ends the local search; the points seen are kept
    return count
