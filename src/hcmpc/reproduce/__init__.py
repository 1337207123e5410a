"""Reproduce Section VI of the paper: figures, ``results.json`` and ``report.md``.

:func:`run` is what ``hcmpc reproduce {scalar,double-integrator,quadrotor,all}`` calls.
Each example writes into its own folder:

* PNG figures (matplotlib, Agg backend);
* ``results.json``: every number of the run (NaN/inf written as ``null``);
* ``report.md``: tables of our number, the paper's, the difference and whether they
  match at the paper's printed precision, the structural checks, the figures and
  the runtime.

``docs/reproduction.md`` explains every mismatch and every reading we chose.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError
from hcmpc.reproduce._common import (
    Progress,
    ProgressCallback,
    Timer,
    environment,
    md_table,
    write_json,
)

NAMES = ("scalar", "double-integrator", "quadrotor")

#: share of the ``all`` run's time each example takes (for the progress fraction)
_WEIGHTS = {"scalar": 0.08, "double-integrator": 0.12, "quadrotor": 0.80}

__all__ = ["NAMES", "ProgressCallback", "run"]


def _runner(name: str):
    if name == "scalar":
        from hcmpc.reproduce import scalar as mod
    elif name == "double-integrator":
        from hcmpc.reproduce import double_integrator as mod  # type: ignore[no-redef]
    else:
        from hcmpc.reproduce import quadrotor as mod  # type: ignore[no-redef]
    return mod.run


def run(name: str, out_dir: str | Path | None = None, fast: bool = False,
        progress: ProgressCallback | None = None) -> dict[str, Any]:
    """Reproduce one example of Section VI (or ``"all"``).

    Parameters
    ----------
    name : {"scalar", "double-integrator", "quadrotor", "all"}
    out_dir : str or Path, optional
        Output folder. Default ``./hcmpc-results/<name>``; for ``"all"`` the
        default is ``./hcmpc-results`` with one sub-folder per example and an
        index ``report.md``/``results.json`` on top.
    fast : bool
        Fewer states, steps and runs (for CI); the numbers of VI-A are still exact.
    progress : callable, optional
        ``progress(message, fraction)``, called with a non-decreasing fraction in
        ``[0, 1]``; the CLI draws its progress bar from it. Nothing is printed here.

    Returns
    -------
    dict
        A summary: output folder, files written, runtime, how many printed
        numbers match and whether the structural checks hold.
    """
    if name not in (*NAMES, "all"):
        raise ConfigError("reproduce.name", f"expected one of {', '.join((*NAMES, 'all'))}, "
                                            f"got {name!r}")
    if out_dir is None:
        out = Path("hcmpc-results") if name == "all" else Path("hcmpc-results") / name
    else:
        out = Path(out_dir)
    top = Progress(progress)
    if name != "all":
        return _run_one(name, out, fast, top)
    timer = Timer()
    parts: dict[str, Any] = {}
    start = 0.0
    for sub in NAMES:
        stop = start + _WEIGHTS[sub]
        parts[sub] = _run_one(sub, out / sub, fast, top.sub(start, stop, f"{sub}: "))
        start = stop
    runtime = timer.elapsed
    env = environment()
    summary = {"name": "all", "out_dir": str(out), "fast": fast, "runtime_s": runtime,
               "checks_hold": all(p["checks_hold"] for p in parts.values()),
               "environment": env, "parts": parts}
    write_json(out / "results.json", summary)
    rows = [[sub, f"[{sub}/report.md]({sub}/report.md)", f"{p['runtime_s']:.1f}",
             f"{p['matched']} / {p['compared']}" if p["compared"] else "n/a (parameters differ)",
             "yes" if p["checks_hold"] else "**no**",
             f"{p['checks_passed']} / {p['checks_total']}"]
            for sub, p in parts.items()]
    text = "\n".join([
        "# hcmpc reproduction of Section VI",
        "",
        (f"Total runtime of `hcmpc reproduce all{' --fast' if fast else ''}`: "
         f"**{runtime:.1f} s** on {env['cpu_count']} CPU(s); load average (1, 5, 15 min) at "
         f"the end: {env['load_average_1_5_15min']} (other work on the machine slows the run)."),
        "",
        md_table(["example", "report", "runtime [s]", "printed numbers matched",
                  "required checks hold?", "statements that hold (all)"], rows),
        "",
        ("The quadrotor and double-integrator parameters are not in the paper, so their "
         "numbers are not comparable; their reports check the paper's structural statements "
         "instead. *Required* checks must hold (a failure is a regression); the paper's other "
         "statements depend on parameters or a machine the paper does not give and are "
         "reported as we see them, holding or not. See docs/reproduction.md."),
        "",
    ])
    (out / "report.md").write_text(text, encoding="utf-8")
    top("done", 1.0)
    return {**summary, "files": ["report.md", "results.json"]}


def _run_one(name: str, out: Path, fast: bool, progress: Progress) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    summary = _runner(name)(out, fast, progress)
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    return {"name": name, "out_dir": str(out), "fast": fast, "files": files, **summary}
