"""``hcmpc bench``: every variant, progress, results always written (``--out`` or a default
file it names) and ``--plot``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hcmpc.bench.options import BenchOptions
from hcmpc.cli._fieldflags import keywords
from hcmpc.config._fields import fields_as
from hcmpc.cli._output import check_outputs, dumps, finalize, fmt, save_json
from hcmpc.cli._simulate import outputs_of, source_inputs
from hcmpc.cli._progress import Reporter
from hcmpc.interrupts import Interrupted, deferred_signals, interrupted, mark_partial


def default_out(name: str) -> Path:
    """Where results go without ``--out``: ``hcmpc-results/bench-NAME.json``."""
    return Path("hcmpc-results") / f"bench-{Path(name).stem}.json"


def cmd_bench(args: argparse.Namespace) -> int:
    from hcmpc.cli._commands import lazy

    run = lazy("hcmpc.bench", "run", "hcmpc bench")
    out = getattr(args, "out", None) or default_out(args.name)
    check_outputs(outputs_of(args, out=out), *source_inputs(args.name))
    kwargs: dict[str, Any] = keywords(args, "bench", BenchOptions)
    if args.backends is not None:
        kwargs["backends"] = [b.strip() for b in args.backends.split(",") if b.strip()]
    stop: Interrupted | None = None
    with Reporter(f"bench {args.name}") as progress:
        progress.stage("building the methods")
        try:
            with fields_as({f"bench.{name}": BenchOptions.field(name).flag for name in kwargs
                            if name in BenchOptions.names()}):  # errors name the flag typed
                result = run(args.name, progress=progress.fraction, **kwargs)
        except KeyboardInterrupt as err:  # the closed loops completed so far are kept
            stop = interrupted(err)
            if not isinstance(stop.partial, dict):
                raise stop from None
            result = stop.partial
    with deferred_signals(raise_after=stop is None):  # a second signal loses nothing
        return _finish(args, result, stop)


def _finish(args: argparse.Namespace, result: Any, stop: Interrupted | None) -> int:
    """Print, write and draw a benchmark result; the exit code."""
    from hcmpc.cli._commands import lazy

    table = lazy("hcmpc.bench", "format_table", "hcmpc bench")
    out = getattr(args, "out", None) or default_out(args.name)
    plot = getattr(args, "plot", None)
    payload = mark_partial(finalize({"command": "bench", "name": args.name, "result": result}),
                           stop, "the closed loops completed before it")
    if args.json:
        print(dumps(payload))
    elif isinstance(payload["result"], dict):
        print(table(payload["result"]))
    else:
        print(fmt(payload["result"]))
    code = 0
    saved = save_json(out, payload, "benchmark")
    where = saved.path
    if saved.note:
        print(f"hcmpc: {'error' if saved.failed else 'warning'}: {saved.note}", file=sys.stderr)
    elif where is not None:
        print(f"hcmpc: bench results written to {where}", file=sys.stderr)
    code = int(saved.failed)
    if plot and isinstance(payload["result"], dict):
        from hcmpc.cli._figures import plot_bench

        code = plot_bench(plot, payload["result"]) or code
    if stop is not None:
        print(f"hcmpc: interrupted by {stop.signal_name}: partial benchmark"
              + (f" written to {where}" if where is not None else " printed above"),
              file=sys.stderr)
        return stop.exit_code
    return code
