"""Text and notebook display shared by the result objects.

A result class that defines ``summary() -> str`` and ``_table() -> (caption,
head, rows)`` and inherits :class:`Displayed` prints its summary
(``print(result)``) and shows as an HTML table in a notebook
(``_repr_html_``). Library code prints nothing itself.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any


def fmt(x: Any, digits: int = 10) -> str:
    """Readable number: ``digits`` significant digits, ``n/a`` for None and non-finite values."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, float) or type(x).__name__.startswith("float"):
        x = float(x)
        return f"{x:.{digits}g}" if math.isfinite(x) else "n/a"
    return str(x)


def text_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Right-aligned columns, one line per row, the header first."""
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(head)]
    out = ["  ".join(h.rjust(w) for h, w in zip(head, widths))]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return out


def html_table(caption: str, head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """An HTML ``<table>`` with a caption and a header row (every cell escaped)."""
    esc = html.escape
    body = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return (f"<table><caption>{esc(caption)}</caption><thead><tr>"
            + "".join(f"<th>{esc(h)}</th>" for h in head)
            + f"</tr></thead><tbody>{body}</tbody></table>")


class Displayed:
    """``print(result)`` gives ``result.summary()``; a notebook shows ``result._table()``."""

    def summary(self) -> str:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def _table(self) -> tuple[str, list[str], list[list[str]]]:  # pragma: no cover
        raise NotImplementedError

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        """Notebook display: the result as a table."""
        return html_table(*self._table())


def closed_loop_rows(run: Any) -> list[list[str]]:
    """``(quantity, value)`` rows of a :class:`~hcmpc.closed_loop.ClosedLoopResult`."""
    times = run.solve_time_stats()
    if run.truncated and run.success:
        J_note = (f"truncated: ||x|| <= {run.tol:g} not reached in {run.steps} steps, a lower "
                  "estimate of the infinite-horizon J")
    elif run.success:
        J_note = f"complete: ||x|| <= {run.tol:g} at step {run.converged_step}"
    else:
        J_note = "the run stopped early"
    rows = [["status", f"{run.status}, {run.steps} steps"],
            ["J (closed-loop cost)", f"{fmt(run.closed_loop_cost)} ({J_note})"],
            ["V(x0)", fmt(run.value_initial)],
            ["x0", str(run.states[0].tolist())],
            ["||x_K|| (last state)", fmt(run.residual_norm, 4)],
            ["largest X1 violation", fmt(run.constraint_violation_max, 3)],
            ["largest slack (soft sets)", fmt(run.slack_max, 3)],
            ["solver's own time [ms]", _stats_text(times)],
            ["step wall time [ms]", _stats_text(run.step_time_stats())
             + " (shift + solve call: size a real-time loop with its max)"]]
    if run.raw_status_counts:
        rows.append(["solver statuses", ", ".join(f"{k} x{v}"
                                                  for k, v in run.raw_status_counts.items())])
    if run.failed_step is not None:
        state = None if run.failed_state is None else run.failed_state.tolist()
        rows.append(["failed", f"at step {run.failed_step}, x = {state}: {run.message}"])
    return rows


def _stats_text(times: dict[str, float]) -> str:
    return f"mean {times['mean']:.3g}, median {times['median']:.3g}, max {times['max']:.3g}"


def closed_loop_summary(run: Any) -> str:
    """The readable multi-line summary of a closed loop."""
    rows = closed_loop_rows(run)
    width = max(len(r[0]) for r in rows)
    return "\n".join(["closed loop:"] + [f"  {k:<{width}}  {v}" for k, v in rows])
