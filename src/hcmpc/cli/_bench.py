"""``hcmpc bench``: every variant, full-precision costs, progress, ``--out`` and ``--plot``."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from hcmpc.cli._output import check_outputs, dumps, finalize, fmt, save_json
from hcmpc.cli._progress import Reporter


def cmd_bench(args: argparse.Namespace) -> int:
    from hcmpc.cli._commands import lazy

    run = lazy("hcmpc.bench", "run", "hcmpc bench")
    table = lazy("hcmpc.bench", "format_table", "hcmpc bench")
    out = getattr(args, "out", None)
    plot = getattr(args, "plot", None)
    check_outputs({"--out": out, "--plot": plot}, {})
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
    if out:
        saved = save_json(out, payload, "benchmark")
        if saved.note:
            print(f"hcmpc: {'error' if saved.failed else 'warning'}: {saved.note}",
                  file=sys.stderr)
        code = int(saved.failed)
    if plot and isinstance(payload["result"], dict):
        from hcmpc.cli._figures import plot_bench

        code = plot_bench(plot, payload["result"]) or code
    return code
