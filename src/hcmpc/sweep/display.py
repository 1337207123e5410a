"""The readable table of a sweep (``print(result)``, ``hcmpc sweep``) and its notebook form."""

from __future__ import annotations

from typing import Any

from hcmpc._display import fmt, text_table

#: certificate columns of the table (when certificates were computed)
TABLE_CERTIFICATES = ("alpha_implicit", "omega_implicit", "alpha_theorem1", "omega_theorem2")


def table(result: Any, with_certificates: bool = True) -> tuple[list[str], list[list[str]]]:
    """Header and cells: one row per ``(N, Ntilde, x0)`` of ``result`` (a SweepResult)."""
    pairs = result.pairs()
    multi = len(result.x0s) > 1
    head = ["N", "Ntilde", *(["x0"] if multi else []), "status", "V(x0)", "J", "steps", "solve ms",
            "step ms"]
    cols = [c for c in TABLE_CERTIFICATES if any(r.get(c) is not None for r in pairs)] \
        if with_certificates else []
    if with_certificates:
        cols.append("alpha")
    head += cols
    rows = []
    for r in pairs:
        cells = [str(r["N"]), str(r["Ntilde"]),
                 *([",".join(f"{v:g}" for v in r["x0"])] if multi else []), r["status"],
                 fmt(r.get("value_initial"), 10), fmt(r.get("closed_loop_cost"), 10),
                 fmt(r.get("steps")), fmt(r.get("mean_solve_ms"), 4),
                 fmt(r.get("mean_step_ms"), 4)]
        rows.append(cells + [fmt(r.get(c), 6) for c in cols])
    return head, rows


def recommendation_line(result: Any) -> str:
    """``recommendation: (N, Ntilde) = (a, b): J <= V(x0)/alpha = B (J = ...); why``, a warning."""
    rec = result.recommendation
    pair = f"(N, Ntilde) = ({rec.N}, {rec.Ntilde})" if rec.N is not None else "none"
    bound = f"{rec.quoted}; " if rec.quoted is not None else ""
    line = f"recommendation: {pair}: {bound}{rec.reason}"
    return line if rec.warning is None else f"{line}\nwarning: {rec.warning}"


def summary(result: Any, with_certificates: bool | None = None, header: bool = True) -> str:
    """The table, whether certificates were computed, and the recommendation.

    ``with_certificates`` defaults to whether any row has them; ``header``
    adds a first line with the source and the row counts.
    """
    if with_certificates is None:
        with_certificates = any(r.certificate for r in result.rows)
    head, rows = table(result, with_certificates)
    out = [] if not header else [f"sweep of {result.source}: {result.mode}, {len(result.rows)} of {result.total} rows "
           f"({result.computed} computed, {result.reused} reused, {result.skipped} skipped, "
           f"{result.failed} failed) in {result.elapsed_s:.3g} s"
           + (f"; interrupted by {result.interrupted_by}" if result.partial else "")]
    out += text_table(head, rows)
    out.append("times: mean per step; solve ms: the solver's own, step ms: the whole step's "
               "wall time (size a real-time loop with it)")
    out.append("certificates: computed (alpha: the largest certified alpha of the pair)"
               if with_certificates else "certificates: skipped (--no-certify)")
    out.append(recommendation_line(result))
    return "\n".join(out)
