"""The answer of a sweep: the cheapest pair ``(N, Ntilde)`` with a certified alpha.

A pair qualifies when its closed loops completed from every swept state and
its certified alpha (the largest certified alpha of the report, the one whose
bound ``J <= V / alpha`` of eq:clbd is tightest; the smallest over the states)
meets ``target_alpha`` (``alpha >= target_alpha``; without a target, any
certified alpha, i.e. ``alpha in (0, 1]``). Among those, the recommendation
is the cheapest by deterministic measures of the pair's problem: the fewest
decision variables, then the fewest constraint rows
(:meth:`~hcmpc.transcription.layout.StageLayout.size`), then the smallest ``N``,
then the smallest ``Ntilde``. Measured solve times are reported beside it
(``mean_solve_ms``) but never rank: on a shared machine their spread between
two identical runs exceeds the differences between pairs, and a recommendation
must not change from one run to the next.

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
        Why this pair (or why none), including the Proposition 5 check.
    target_alpha : float or None
    alpha, omega : float or None
        The pair's certified alpha and omega.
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
        Pairs that qualified.
    """

    N: int | None
    Ntilde: int | None
    reason: str
    target_alpha: float | None = None
    alpha: float | None = None
    alpha_by: str | None = None
    omega: float | None = None
    mean_solve_ms: float | None = None
    variables: int | None = None
    constraints: int | None = None
    stabilizing_horizon: float | None = None
    proposition5: bool | None = None
    candidates: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"N": self.N, "Ntilde": self.Ntilde, "reason": self.reason,
                "target_alpha": self.target_alpha, "alpha": self.alpha,
                "alpha_by": self.alpha_by, "omega": self.omega,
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


def recommend(rows: Sequence[SweepRow], target_alpha: float | None = None) -> Recommendation:
    """The cheapest pair whose certified alpha meets ``target_alpha`` (see the module doc).

    Parameters
    ----------
    rows : sequence of SweepRow
        A sweep's rows (any states; skipped and failed rows never qualify).
    target_alpha : float in (0, 1], optional
        Required certified alpha; default: any certified alpha.
    """
    target = check_target(target_alpha)
    pairs = summarize_pairs(list(rows))
    need = f">= {target:g}" if target is not None else "in (0, 1]"
    ok = [p for p in pairs if p.all_completed and p.alpha is not None
          and (target is None or p.alpha >= target)]
    if not ok:
        return Recommendation(N=None, Ntilde=None, target_alpha=target,
                              reason=_none_reason(pairs, need))
    best = min(ok, key=_cost)
    holds, prop5 = _proposition5(best)
    omega = f", omega = {best.omega:.4g}" if best.omega is not None else ""
    variables, constraints = best.problem_size or (None, None)
    size = ("the fewest decision variables and constraints "
            f"({variables} and {constraints}, then the smallest N and Ntilde)"
            if best.problem_size else "the smallest N, then Ntilde (no problem size stored)")
    reason = (f"{size} of the {len(ok)} pair{'s' if len(ok) != 1 else ''} with a certified "
              f"alpha {need}: alpha = {best.alpha:.6g} ({best.alpha_by}){omega}; {prop5}")
    return Recommendation(N=best.N, Ntilde=best.Ntilde, reason=reason, target_alpha=target,
                          alpha=best.alpha, alpha_by=best.alpha_by, omega=best.omega,
                          mean_solve_ms=best.mean_solve_ms, variables=variables,
                          constraints=constraints,
                          stabilizing_horizon=best.stabilizing_horizon, proposition5=holds,
                          candidates=len(ok))


def _cost(pair: PairSummary) -> tuple:
    """Deterministic ranking key: problem size (stored rows without one last), N, Ntilde."""
    return (pair.problem_size is None, pair.problem_size or (0, 0), pair.N, pair.Ntilde)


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
