"""``hcmpc bench``: every variant, progress, results always written (``--out`` or a default
file it names) and ``--plot``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hcmpc.cli._output import check_out_path, dumps, finalize, fmt, save_json
from hcmpc.cli._progress import Reporter


def default_out(name: str) -> Path:
    """Where results go without ``--out``: ``hcmpc-results/bench-NAME.json``."""
    return Path("hcmpc-results") / f"bench-{Path(name).stem}.json"


def cmd_bench(args: argparse.Namespace) -> int:
    from hcmpc.cli._commands import lazy

    run = lazy("hcmpc.bench", "run", "hcmpc bench")
    table = lazy("hcmpc.bench", "format_table", "hcmpc bench")
    out = getattr(args, "out", None) or default_out(args.name)
    plot = getattr(args, "plot", None)
    check_out_path(out, {})
    kwargs: dict[str, Any] = {"steps": args.steps}
    if args.repeat is not None:
        kwargs["repeat"] = args.repeat
    if args.backends is not None:
        kwargs["backends"] = [b.strip() for b in args.backends.split(",") if b.strip()]
    with Reporter(f"bench {args.name}") as progress:
        progress.stage("building the methods")
        result = run(args.name, progress=progress.fraction, **kwargs)
    payload = finalize({"command": "bench", "name": args.name, "result": result})
    if args.json:
        print(dumps(payload))
    elif isinstance(payload["result"], dict):
        print(table(payload["result"]))
    else:
        print(fmt(payload["result"]))
    code = 0
    where, note = save_json(out, payload, "benchmark")
    if note:
        print(f"hcmpc: warning: {note}", file=sys.stderr)
    elif where is not None:
        print(f"hcmpc: bench results written to {where}", file=sys.stderr)
    if plot and isinstance(payload["result"], dict):
        from hcmpc.cli._figures import plot_bench

        code = plot_bench(plot, payload["result"])
    return code
