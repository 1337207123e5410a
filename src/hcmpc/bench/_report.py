"""Readable output of a benchmark: one table per variant, costs at full precision."""

from __future__ import annotations

from typing import Any

#: peers' packages and how to install them
PEER_PACKAGES = {"do_mpc": 'pip install "hcmpc[bench]"'}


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
    """A closed-loop cost at full precision (the shortest repr that round-trips)."""
    return "n/a" if v is None else repr(float(v))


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

    The closed-loop cost ``J`` is printed at full precision (Python's
    shortest round-trip ``repr``); rows that could not run show their error
    (with the install command when a peer package is missing).
    """
    settings = result.get("settings", {})
    machine = result.get("machine", {})
    lines = [(f"hcmpc bench {result.get('benchmark', '')}: {settings.get('steps')} steps x "
              f"{settings.get('repeat')} repeats, {machine.get('cpu', '')}")]
    top = result.get("results", {})
    labels = list(result.get("variants") or {})
    width = max([22, *(len(str(r)) + 2 for r in top)])
    for label in labels:
        lines.append("")
        primary = " (primary)" if label == result.get("primary_variant") else ""
        variant = result["variants"][label]
        x0 = f" from x0 = {variant['x0']}" if variant.get("x0") is not None else ""
        lines.append(f"[{label}]{primary} {variant.get('description', '')}{x0}")
        header = f"{'method':<{width}}" + "".join(f"{h:>{len(format(0.0, f))}}"
                                                 for h, _, f in COLUMNS[:5])
        header += f"  {'J':<22}" + "".join(f"{h:>{len(format(0.0, f))}}" for h, _, f in COLUMNS[5:])
        lines.append(header)
        for row, res in top.items():
            m = res.get("variants", {}).get(label, res) if len(labels) > 1 else res
            if "error" in m and m.get("median_ms") is None:
                lines.append(f"{row:<{width}}error: {m['error']}")
                continue
            text = f"{row:<{width}}" + "".join(_fmt(m.get(k), f) for _, k, f in COLUMNS[:5])
            text += f"  {_cost(m.get('closed_loop_cost')):<22}"
            text += "".join(_fmt(m.get(k), f) for _, k, f in COLUMNS[5:])
            if m.get("error"):
                text += f"  ({m['error']})"
            lines.append(text)
    lines.append("")
    lines.append(f"peak RSS {result.get('peak_rss_mb')} MB, wall {result.get('wall_s')} s")
    return "\n".join(lines)
