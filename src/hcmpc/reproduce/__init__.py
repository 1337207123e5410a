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

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from hcmpc._io import atomic_write_text
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted, mark_partial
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
    for folder in [out] + ([out / sub for sub in NAMES] if name == "all" else []):
        prepare_out_dir(folder)
    top = Progress(progress)
    try:
        if name != "all":
            return _run_one(name, out, fast, top)
        return _run_all(out, fast, top)
    except OSError as err:
        where = f" {err.filename}" if err.filename else f" in {out}"
        raise HCMPCError(f"reproduce: cannot write{where}: {err.strerror or err}; the files "
                         f"already in {out} are complete") from err


def prepare_out_dir(out: Path) -> None:
    """Create ``out`` and check that files can be written there, before any work.

    Raises
    ------
    ConfigError
        ``out`` is a file, cannot be created, or is not writable (one line).
    """
    if out.exists() and not out.is_dir():
        raise ConfigError("reproduce.out_dir", f"{str(out)!r} exists and is not a directory; "
                                               "give --out a folder (new or existing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-check-", suffix=".tmp", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError("reproduce.out_dir", f"cannot write into {str(out)!r}: "
                                               f"{err.strerror or err}; give --out a writable "
                                               "folder") from err


def _run_all(out: Path, fast: bool, top: Progress) -> dict[str, Any]:
    timer = Timer()
    parts: dict[str, Any] = {}
    start = 0.0
    try:
        for sub in NAMES:
            stop = start + _WEIGHTS[sub]
            parts[sub] = _run_one(sub, out / sub, fast, top.sub(start, stop, f"{sub}: "))
            start = stop
    except KeyboardInterrupt as err:
        stopped = interrupted(err)
        index = mark_partial({"name": "all", "out_dir": str(out), "fast": fast,
                              "runtime_s": timer.elapsed, "parts": parts},
                             stopped, f"{', '.join(parts) or 'no example'}")
        with deferred_signals(raise_after=False):  # a second signal does not cut the write
            write_json(out / "results.json", index)
        stopped.partial = index
        stopped.note = f"complete examples and partial results in {out}"
        raise stopped from None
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
    atomic_write_text(out / "report.md", text)
    top("done", 1.0)
    return {**summary, "files": ["report.md", "results.json"]}


def _run_one(name: str, out: Path, fast: bool, progress: Progress) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    try:
        summary = _runner(name)(out, fast, progress)
    except KeyboardInterrupt as err:
        with deferred_signals(raise_after=False):  # a second signal does not cut the writes
            stopped = _partial(name, out, fast, started, interrupted(err))
        raise stopped from None
    files = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
    return {"name": name, "out_dir": str(out), "fast": fast, "files": files, **summary}


def _partial(name: str, out: Path, fast: bool, started: float, err: Interrupted) -> Interrupted:
    """Mark ``out`` as an interrupted run: results.json and report.md say what is complete."""
    written = sorted(p.name for p in out.iterdir()
                     if p.is_file() and not p.name.startswith(".")
                     and p.name not in ("results.json", "report.md")
                     and p.stat().st_mtime >= started - 1.0)
    data = mark_partial({"example": name, "fast": fast, "runtime_s": time.time() - started,
                         "figures_written": written}, err,
                        "the files listed in figures_written" if written else "no file")
    write_json(out / "results.json", data)
    lines = [f"# {name}: interrupted", "",
             (f"This run was interrupted by {err.signal_name} after {data['runtime_s']:.1f} s, "
             "before its numbers and checks were complete. Only these files were written by "
             "it (each one is complete):"), ""]
    lines += [f"- {f}" for f in written] or ["- none"]
    lines += ["", f"Rerun `hcmpc reproduce {name}` for the full report.", ""]
    atomic_write_text(out / "report.md", "\n".join(lines))
    err.partial = data
    err.note = f"partial results in {out}"
    return err
