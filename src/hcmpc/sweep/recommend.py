"""The answer of a sweep: a pair ``(N, Ntilde)`` whose certified bound a user can quote.

A pair qualifies when its closed loops completed from every swept state and
its certified alpha (the largest certified alpha of the report, the one whose
bound ``J <= V / alpha`` of eq:clbd is tightest; the smallest over the states)
meets the target, ``alpha >= target_alpha``. Without a given target the
target is the declared default of
:attr:`~hcmpc.sweep.options.SweepOptions.target_alpha` (``0.5``: the
closed-loop cost is certified within ``1 / 0.5 = 2`` times ``V(x0)``), so the
recommendation never quotes a bound many times the cost it bounds.

Among the qualifying pairs the recommendation is, deterministically, the one
with the smallest ``Ntilde`` (the longest certified stretch ``N - Ntilde + 1``
of the horizon under the near-term set, what HC-MPC is used for), then the
cheapest problem: the fewest decision variables, then the fewest constraint
rows (:meth:`~hcmpc.transcription.layout.StageLayout.size`), then the smallest
``N``. Measured solve times are reported beside it (``mean_solve_ms``) but
never rank: on a shared machine their spread between two identical runs
exceeds the differences between pairs, and a recommendation must not change
from one run to the next.

When no pair reaches the target, the pair with the largest certified alpha
(completed closed loops, ties ranked as above) is shown instead, with
``meets_target = False`` and a ``warning`` that says so. Beside the pair the
recommendation states its bound ``V(x0) / alpha`` (eq:clbd; the largest over
the swept states) and the closed-loop ``J`` it bounds.

The pair is checked against Proposition 5 (eq:stabhoriz) when the report
knows its constants (``C1, C2, sigma1, sigma2, delta``, i.e. when ``sigma``
is given): ``N - Ntilde + 1 >= stabilizing_horizon`` is the paper's
sufficient horizon condition for a positive alpha. It is sufficient, not
necessary, so a pair certified directly but below it is still recommended;
the reason says which holds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hcmpc._validate import as_float
from hcmpc.exceptions import ConfigError
from hcmpc.sweep.result import PairSummary, SweepRow, summarize_pairs


@dataclass(frozen=True, kw_only=True)
class Recommendation:
    """The recommended pair (``N``, ``Ntilde`` are ``None`` when no pair qualifies).

    Attributes
    ----------
    N, Ntilde : int or None
    reason : str
        Why this pair (or why none), its bound, and the Proposition 5 check.
    target_alpha : float or None
        The target the pair had to reach (the default when none was given).
    alpha, omega : float or None
        The pair's certified alpha and omega.
    bound : float or None
        The certified bound on the closed-loop cost, ``V(x0) / alpha`` (eq:clbd;
        the largest over the swept states).
    closed_loop_cost : float or None
        The ``J`` that ``bound`` bounds (of the same state).
    meets_target : bool
        ``alpha >= target_alpha``; ``False``: no pair reached it, and this is
        the pair with the largest certified alpha (``warning`` says so).
    warning : str or None
        Why the pair misses the target, when it does.
    alpha_by : str or None
        The certificate that gave ``alpha`` (``alpha_rdp``, ``alpha_implicit``...).
    mean_solve_ms : float or None
        The pair's measured mean solve time (reported, not ranked by).
    variables, constraints : int or None
        The pair's problem size (what the recommendation ranks by).
    stabilizing_horizon : float or None
        Proposition 5's horizon, when known.
    proposition5 : bool or None
        ``N - Ntilde + 1 >= stabilizing_horizon`` (``None``: not known).
    candidates : int
        Pairs that reached the target.
    """

    N: int | None
    Ntilde: int | None
    reason: str
    target_alpha: float | None = None
    alpha: float | None = None
    alpha_by: str | None = None
    omega: float | None = None
    bound: float | None = None
    closed_loop_cost: float | None = None
    meets_target: bool = False
    warning: str | None = None
    mean_solve_ms: float | None = None
    variables: int | None = None
    constraints: int | None = None
    stabilizing_horizon: float | None = None
    proposition5: bool | None = None
    candidates: int = 0

    @property
    def quoted(self) -> str | None:
        """``J <= V(x0)/alpha = B (J = ...)``: the bound to quote (``None`` without one)."""
        if self.bound is None or self.closed_loop_cost is None:
            return None
        return f"J <= V(x0)/alpha = {self.bound:.6g} (J = {self.closed_loop_cost:.6g})"

    def to_dict(self) -> dict[str, Any]:
        return {"N": self.N, "Ntilde": self.Ntilde, "reason": self.reason,
                "target_alpha": self.target_alpha, "alpha": self.alpha,
                "alpha_by": self.alpha_by, "omega": self.omega, "bound": self.bound,
                "closed_loop_cost": self.closed_loop_cost, "meets_target": self.meets_target,
                "warning": self.warning,
                "mean_solve_ms": self.mean_solve_ms, "variables": self.variables,
                "constraints": self.constraints,
                "stabilizing_horizon": self.stabilizing_horizon,
                "proposition5": self.proposition5, "candidates": self.candidates}


def check_target(target_alpha: Any, field: str = "target_alpha") -> float | None:
    """``None`` or a number in ``(0, 1]`` (a certified alpha never exceeds 1)."""
    if target_alpha is None:
        return None
    value = as_float(field, target_alpha)
    if not 0.0 < value <= 1.0:
        raise ConfigError(field, f"a target alpha must lie in (0, 1] (certified alphas do), got "
                                 f"{value}")
    return value


def _proposition5(pair: PairSummary) -> tuple[bool | None, str]:
    horizon = pair.stabilizing_horizon
    held = pair.N - pair.Ntilde + 1
    if horizon is None or not math.isfinite(horizon):
        return None, ("Proposition 5 (eq:stabhoriz) not checked: its constants need the decay "
                      "rates sigma (give [certify] sigma or --sigma; 'auto' chooses them)")
    if held >= horizon:
        return True, (f"Proposition 5 (eq:stabhoriz) holds: N - Ntilde + 1 = {held} >= "
                      f"{horizon:g}")
    return False, (f"Proposition 5 (eq:stabhoriz) does not hold: N - Ntilde + 1 = {held} < "
                   f"{horizon:g}; its condition is only sufficient, and alpha is certified "
                   "directly")


def default_target() -> float:
    """The target alpha without a given one: the declared ``SweepOptions.target_alpha``."""
    from hcmpc.sweep.options import SweepOptions  # options validates with check_target

    return float(SweepOptions.field("target_alpha").default)


def recommend(rows: Sequence[SweepRow], target_alpha: float | None = None) -> Recommendation:
    """The pair to use: smallest ``Ntilde``, then cheapest, reaching the target (module doc).

    Parameters
    ----------
    rows : sequence of SweepRow
        A sweep's rows (any states; skipped and failed rows never qualify).
    target_alpha : float in (0, 1], optional
        Required certified alpha; default: :func:`default_target`.
    """
    target = check_target(target_alpha)
    if target is None:
        target = default_target()
    pairs = summarize_pairs(list(rows))
    need = f">= {target:g}"
    usable = [p for p in pairs if p.all_completed and p.alpha is not None]
    ok = [p for p in usable if p.alpha is not None and p.alpha >= target]
    if not usable:
        return Recommendation(N=None, Ntilde=None, target_alpha=target,
                              reason=_none_reason(pairs, need))
    if ok:
        best = min(ok, key=_cost)
        why = (f"the smallest Ntilde, then {_size_text(best)}, of the {len(ok)} "
               f"pair{'s' if len(ok) != 1 else ''} with a certified alpha {need}")
        warning = None
    else:
        best = min(usable, key=lambda p: (-(p.alpha or 0.0), *_cost(p)))
        warning = (f"no pair reaches the target alpha {need} ({_target_text(target)}); "
                   f"showing the pair with the largest certified alpha, {best.alpha:.6g}: its "
                   "bound is weaker than the target's (widen the grid, e.g. a larger N, or "
                   "lower --target-alpha)")
        why = f"the largest certified alpha of the {len(usable)} certified pairs"
    return _recommendation(best, target, why, warning, len(ok))


def _recommendation(best: PairSummary, target: float, why: str, warning: str | None,
                    candidates: int) -> Recommendation:
    holds, prop5 = _proposition5(best)
    omega = f", omega = {best.omega:.4g}" if best.omega is not None else ""
    variables, constraints = best.problem_size or (None, None)
    bound, cost = _bound(best)
    reason = f"{why}: alpha = {best.alpha:.6g} ({best.alpha_by}){omega}; {prop5}"
    return Recommendation(N=best.N, Ntilde=best.Ntilde, reason=reason, target_alpha=target,
                          alpha=best.alpha, alpha_by=best.alpha_by, omega=best.omega,
                          bound=bound, closed_loop_cost=cost, meets_target=warning is None,
                          warning=warning, mean_solve_ms=best.mean_solve_ms,
                          variables=variables, constraints=constraints,
                          stabilizing_horizon=best.stabilizing_horizon, proposition5=holds,
                          candidates=candidates)


def _size_text(pair: PairSummary) -> str:
    if not pair.problem_size:
        return "the smallest N (no problem size stored)"
    variables, constraints = pair.problem_size
    return (f"the fewest decision variables and constraints ({variables} and {constraints}, "
            "then the smallest N)")


def _target_text(target: float) -> str:
    """What the target means: ``J`` within ``1 / target`` times ``V(x0)``."""
    default = " (the default; --target-alpha sets it)" if target == default_target() else ""
    return f"J certified within {1.0 / target:.3g}x V(x0){default}"


def _bound(pair: PairSummary) -> tuple[float | None, float | None]:
    """The largest ``V(x0) / alpha`` over the pair's states (eq:clbd) and that state's ``J``."""
    found = [(r.value_initial / r.alpha, r.closed_loop_cost) for r in pair.rows
             if r.alpha and r.value_initial is not None and r.closed_loop_cost is not None]
    if not found:
        return None, None
    bound, cost = max(found)
    return float(bound), float(cost)


def _cost(pair: PairSummary) -> tuple:
    """Deterministic ranking key: Ntilde, problem size (rows without one last), N."""
    return (pair.Ntilde, pair.problem_size is None, pair.problem_size or (0, 0), pair.N)


def _none_reason(pairs: list[PairSummary], need: str) -> str:
    if not pairs:
        return "no pair was evaluated (every pair of the grid is skipped or missing)"
    rows = [r for p in pairs for r in p.rows]
    if not any(r.certificate for r in rows):
        if any(r.mode == "none" for r in rows):
            return "no certificates were computed (closed loops only); nothing to recommend"
        return "no pair has a certification report (every certification failed; see the rows)"
    certified = [p for p in pairs if p.alpha is not None]
    if not certified:
        return f"no pair has a certified alpha {need} (no alpha is certified for any pair)"
    best = max(certified, key=lambda p: p.alpha or 0.0)
    return (f"no pair has a certified alpha {need} with completed closed loops; the largest "
            f"certified alpha is {best.alpha:.6g} at (N, Ntilde) = ({best.N}, {best.Ntilde})")
