"""Shared pieces of the reproduction runs: progress, paper comparisons, JSON, Markdown, figures.

Nothing here prints: progress goes to a callback the caller passes (the CLI
draws the bar), diagnostics go to :mod:`logging`. Every file is written
atomically (:mod:`hcmpc._io`): a figure, ``results.json`` or ``report.md``
is whole or absent, never truncated.
"""

from __future__ import annotations

import logging
import math
import platform
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc._io import atomic_path, atomic_write_text
from hcmpc._json import dumps, json_ready  # noqa: F401 - json_ready re-exported
from hcmpc.exceptions import HCMPCError

log = logging.getLogger("hcmpc.reproduce")

#: ``progress(message, fraction)`` with ``fraction`` in ``[0, 1]``, non-decreasing.
ProgressCallback = Callable[[str, float], None]


class Progress:
    """Maps a stage's local fraction into the caller's overall ``[start, stop]`` range."""

    def __init__(self, callback: ProgressCallback | None, start: float = 0.0,
                 stop: float = 1.0, prefix: str = "") -> None:
        self.callback = callback
        self.start = start
        self.stop = stop
        self.prefix = prefix
        self._last = start

    def __call__(self, message: str, fraction: float) -> None:
        fraction = min(1.0, max(0.0, float(fraction)))
        value = max(self._last, self.start + (self.stop - self.start) * fraction)
        self._last = value
        text = f"{self.prefix}{message}"
        log.info("%s (%.0f%%)", text, 100.0 * value)
        if self.callback is not None:
            self.callback(text, value)

    def sub(self, start: float, stop: float, prefix: str = "") -> Progress:
        """A child covering ``[start, stop]`` of this stage's local range."""
        span = self.stop - self.start
        return Progress(self.callback, self.start + span * start, self.start + span * stop,
                        self.prefix + prefix)


# --- comparisons with the paper --------------------------------------------------------------


def printed_decimals(paper: str) -> int:
    """Decimals the paper prints (``"0.138" -> 3``, ``"33" -> 0``)."""
    text = paper.strip().lstrip("+-")
    return len(text.split(".", 1)[1]) if "." in text else 0


def matches_printed(ours: float | None, paper: str) -> bool | None:
    """Whether ``ours`` rounds to the paper's number at the paper's printed precision."""
    if ours is None or not math.isfinite(float(ours)):
        return None
    d = printed_decimals(paper)
    mine = f"{float(ours):.{d}f}"
    theirs = f"{float(paper):.{d}f}"
    # "-0.000" and "0.000" are the same printed number
    return float(mine) == float(theirs)


@dataclass
class Comparison:
    """One row of a paper-versus-ours table."""

    key: str
    quantity: str
    ours: float | None
    paper: str | None
    note: str = ""
    comparable: bool = True  # False where the paper's parameters differ from ours
    primary: bool = True  # False for extra rows (alternative readings) shown for context

    @property
    def difference(self) -> float | None:
        if self.ours is None or self.paper is None or not math.isfinite(float(self.ours)):
            return None
        return float(self.ours) - float(self.paper)

    @property
    def match(self) -> bool | None:
        if not self.comparable or self.paper is None:
            return None
        return matches_printed(self.ours, self.paper)

    def to_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "quantity": self.quantity,
            "ours": self.ours,
            "paper": None if self.paper is None else float(self.paper),
            "paper_printed": self.paper,
            "difference": self.difference,
            "match_at_printed_precision": self.match,
            "comparable": self.comparable,
            "primary": self.primary,
            "note": self.note,
        }


@dataclass
class Check:
    """A statement checked on our numbers.

    ``required`` statements must hold for the reproduction to be correct (a failure
    is a regression); the others are statements of the paper that depend on
    parameters or a machine the paper does not give, reported as we see them.
    """

    key: str
    statement: str
    holds: bool | None
    detail: str
    required: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "statement": self.statement, "holds": self.holds,
                "detail": self.detail, "required": self.required}


def check_summary(checks: Sequence[Check]) -> dict[str, Any]:
    """``checks_hold``: every required statement holds; counts over all statements."""
    return {
        "checks_hold": all(c.holds for c in checks if c.required),
        "checks_passed": sum(1 for c in checks if c.holds),
        "checks_total": sum(1 for c in checks if c.holds is not None),
        "not_holding": [c.key for c in checks if c.holds is False],
    }


def comparison_table(rows: Sequence[Comparison]) -> str:
    body = []
    for r in rows:
        if r.match is None:
            verdict = "n/a" if not r.comparable else "-"
        else:
            verdict = "yes" if r.match else "**no**"
        label = r.quantity if r.primary else f"{r.quantity} *(extra)*"
        body.append([label, fmt(r.ours), r.paper if r.paper is not None else "-",
                     fmt(r.difference, 3), verdict, r.note])
    return md_table(["quantity", "ours", "paper", "difference", "match at printed precision?",
                     "note"], body)


def check_table(rows: Sequence[Check]) -> str:
    body = [[c.statement, "required" if c.required else "paper's statement, as seen",
             {True: "yes", False: "**no**", None: "n/a"}[c.holds], c.detail] for c in rows]
    return md_table(["statement", "kind", "holds in our run?", "what we see"], body)


def need(value: float | None, what: str) -> float:
    """A number the run cannot go on without; raises :class:`HCMPCError` naming it."""
    if value is None or not math.isfinite(float(value)):
        raise HCMPCError(f"reproduce: {what} is unavailable (got {value!r})")
    return float(value)


def numbers(constants: Mapping[str, float | None]) -> dict[str, float]:
    """The available constants of a certification report, as floats."""
    return {k: float(v) for k, v in constants.items() if v is not None}


# --- formatting ------------------------------------------------------------------------------


def fmt(x: Any, digits: int = 6) -> str:
    """Readable number: ``digits`` significant digits, ``n/a`` for missing values."""
    if x is None:
        return "n/a"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        v = float(x)
        if not math.isfinite(v):
            return "n/a"
        if v == 0.0:
            return "0"
        return f"{v:.{digits}g}"
    return str(x)


def md_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        text = v if isinstance(v, str) else fmt(v)
        return text.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


# --- JSON ------------------------------------------------------------------------------------


def write_json(path: Path, payload: Any) -> Path:
    """Write ``payload`` (JSON-ready, NaN as null) to ``path`` atomically."""
    return atomic_write_text(path, dumps(payload) + "\n")


def environment() -> dict[str, Any]:
    """Versions and machine, so that timings can be read in context."""
    import os
    from importlib.metadata import PackageNotFoundError, version

    def ver(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:  # not available on every platform
        load = None
    return {
        "load_average_1_5_15min": load,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        **{name: ver(name) for name in ("hcmpc", "numpy", "scipy", "casadi", "daqp",
                                        "matplotlib")},
    }


# --- figures ---------------------------------------------------------------------------------


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3,
                         "legend.fontsize": 9, "figure.dpi": 110})
    return plt


def save(fig: Any, out_dir: Path, name: str, tight: bool = True) -> str:
    """Write ``fig`` to ``out_dir / name`` atomically (an interrupt leaves no partial image)."""
    import matplotlib.pyplot as plt

    try:
        if tight:
            fig.tight_layout()
        with atomic_path(out_dir / name) as tmp:
            fig.savefig(tmp, dpi=130, format=Path(name).suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return name


@dataclass
class Timer:
    start: float = field(default_factory=time.perf_counter)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.start


def finish(example: str, section: str, out_dir: Path, fast: bool, timer: Timer,
           data: dict[str, Any], figs: dict[str, str], rows: Sequence[Comparison],
           chk: Sequence[Check], render: Any, progress: Progress) -> dict[str, Any]:
    """Write ``results.json`` and ``report.md`` of one example and return its summary.

    ``render(runtime)`` returns the report text; the summary counts the primary
    comparisons matched at the paper's printed precision and the checks.
    """
    runtime = timer.elapsed
    results = {"example": example, "section": section, "fast": fast, "runtime_s": runtime,
               "environment": environment(), "figures": figs,
               "comparisons": [r.to_dict() for r in rows], "checks": [c.to_dict() for c in chk],
               **data}
    write_json(out_dir / "results.json", results)
    atomic_write_text(out_dir / "report.md", render(runtime))
    progress(f"{example} done", 1.0)
    return {"runtime_s": runtime,
            "matched": sum(1 for r in rows if r.match and r.primary),
            "compared": sum(1 for r in rows if r.match is not None and r.primary),
            **check_summary(chk),
            "checks": {c.key: c.holds for c in chk}}
