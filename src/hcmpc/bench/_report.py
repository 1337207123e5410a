"""Readable output of a benchmark: one table per variant, costs to ten significant digits.

An optional peer that is not installed is not a row: the table says once that it
was skipped, with its install command.
"""

from __future__ import annotations

from typing import Any

#: peers' packages and how to install them
PEER_PACKAGES = {"do_mpc": 'pip install "hcmpc[bench]"'}
#: the row of each optional peer and the package it needs
PEER_MODULES = {"do-mpc": "do_mpc"}
#: significant digits of J in the table: the converged backends agree to about 1e-9
#: relatively (the dJ/J column), so more digits are noise; the JSON keeps every digit
J_DIGITS = 10


def absent_peers(selected: list[str] | None) -> dict[str, str]:
    """The optional peers asked for (all when ``selected`` is None) whose package is missing."""
    import importlib.util

    return {row: f"not installed; install it with: {PEER_PACKAGES[module]}"
            for row, module in PEER_MODULES.items()
            if (selected is None or row in selected) and importlib.util.find_spec(module) is None}


def peer_hint(err: BaseException) -> str:
    """``"; install it with: ..."`` when ``err`` is a missing peer package, else ``""``."""
    if isinstance(err, ModuleNotFoundError) and err.name in PEER_PACKAGES:
        return f" (not installed; install it with: {PEER_PACKAGES[err.name]})"
    return ""


def _fmt(v: Any, spec: str) -> str:
    if v is None:
        return "-".rjust(len(format(0.0, spec)))
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def _cost(v: Any) -> str:
    """A closed-loop cost to :data:`J_DIGITS` significant digits."""
    return "n/a" if v is None else f"{float(v):.{J_DIGITS}g}"


#: (header, key, format) of the columns
COLUMNS = (
    ("median ms", "median_ms", "10.3f"), ("mean ms", "mean_ms", "10.3f"),
    ("p95 ms", "p95_ms", "10.3f"), ("max ms", "max_ms", "10.3f"),
    ("step0 ms", "step0_ms", "10.1f"), ("dJ/J ipopt", "rel_cost_vs_hcmpc_ipopt", "12.1e"),
    ("viol", "max_violation", "10.1e"), ("iters", "mean_iterations", "7.1f"),
    ("x do-mpc", "speedup_vs_do_mpc", "10.1f"), ("build s", "build_s", "9.1f"),
)


def format_table(result: dict) -> str:
    """Plain-text tables of a :func:`hcmpc.bench.run` result: every variant, every row.

    The closed-loop cost ``J`` is printed to :data:`J_DIGITS` significant
    digits; rows that could not run show their error; optional peers that are
    not installed (``absent_peers``) are said once, with the install command.
    """
    settings = result.get("settings", {})
    machine = result.get("machine", {})
    lines = [(f"hcmpc bench {result.get('benchmark', '')}: {settings.get('steps')} steps x "
              f"{settings.get('repeat')} repeats, {machine.get('cpu', '')}")]
    top = result.get("results", {})
    labels = list(result.get("variants") or {})
    width = max([22, *(len(str(r)) + 2 for r in top)])
    jw = J_DIGITS + 6
    for label in labels:
        lines.append("")
        primary = " (primary)" if label == result.get("primary_variant") else ""
        variant = result["variants"][label]
        x0 = f" from x0 = {variant['x0']}" if variant.get("x0") is not None else ""
        lines.append(f"[{label}]{primary} {variant.get('description', '')}{x0}")
        header = f"{'method':<{width}}" + "".join(f"{h:>{len(format(0.0, f))}}"
                                                 for h, _, f in COLUMNS[:5])
        header += f"  {'J':<{jw}}" + "".join(f"{h:>{len(format(0.0, f))}}" for h, _, f in COLUMNS[5:])
        lines.append(header)
        for row, res in top.items():
            m = res.get("variants", {}).get(label, res) if len(labels) > 1 else res
            if "error" in m and m.get("median_ms") is None:
                lines.append(f"{row:<{width}}error: {m['error']}")
                continue
            text = f"{row:<{width}}" + "".join(_fmt(m.get(k), f) for _, k, f in COLUMNS[:5])
            text += f"  {_cost(m.get('closed_loop_cost')):<{jw}}"
            text += "".join(_fmt(m.get(k), f) for _, k, f in COLUMNS[5:])
            if m.get("error"):
                text += f"  ({m['error']})"
            lines.append(text)
    lines.append("")
    for row, why in (result.get("absent_peers") or {}).items():
        lines.append(f"{row}: skipped, {why}")
    lines.append(f"peak RSS {result.get('peak_rss_mb')} MB, wall {result.get('wall_s')} s")
    return "\n".join(lines)
