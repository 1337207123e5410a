"""MkDocs hooks: pages generated from code, so they cannot drift from it.

``<!-- hcmpc:config-reference -->`` becomes the configuration reference
(:func:`hcmpc.config.reference.render_markdown`, from the schema code),
``<!-- hcmpc:cli-reference -->`` the ``--help`` of every ``hcmpc`` command,
``<!-- hcmpc:solver-options -->`` every backend's option table
(:func:`hcmpc.solvers._docs.render_markdown`, from the declarations), and
``<!-- hcmpc:result FILE AGG PATH FORMAT -->`` a number measured by a benchmark:
``AGG`` (``max``, ``min``, ``value`` or ``count``) of the values at the dotted
``PATH`` (``*`` for every entry) of ``benchmarks/results/FILE``, formatted with
``FORMAT`` (e.g. ``.1f``). Timing and count statements in the docs are written so,
never typed.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

CONFIG_MARK = "<!-- hcmpc:config-reference -->"
CLI_MARK = "<!-- hcmpc:cli-reference -->"
RESULT_MARK = re.compile(r"<!-- hcmpc:result (\S+) (max|min|value|count) (\S+) (\S+) -->")
RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
_AGGREGATE = {"max": max, "min": min, "count": len, "value": lambda v: v[0]}


def _values(data: Any, path: list[str]) -> list[Any]:
    if not path:
        return [data]
    head, rest = path[0], path[1:]
    if head == "*":
        items = data.values() if isinstance(data, dict) else data
        return [v for item in items for v in _values(item, rest)]
    return _values(data[head], rest)


def result(file: str, aggregate: str, path: str, spec: str) -> str:
    """The number a ``hcmpc:result`` marker stands for (KeyError: the path is not there)."""
    data = json.loads((RESULTS / file).read_text())
    values = [v for v in _values(data, path.split(".")) if v is not None]
    return format(_AGGREGATE[aggregate](values), spec)


def _cli_reference() -> str:
    from hcmpc.cli.main import build_parser

    parser = build_parser()
    parser.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=96)
    parts = ["## hcmpc", "", "```text", parser.format_help().rstrip(), "```", ""]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        command.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=96)
        parts += [f"## hcmpc {name}", "", "```text", command.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if CONFIG_MARK in markdown:
        from hcmpc.config.reference import render_markdown

        markdown = markdown.replace(CONFIG_MARK, render_markdown())
    if CLI_MARK in markdown:
        markdown = markdown.replace(CLI_MARK, _cli_reference())
    from hcmpc.solvers._docs import MARK as SOLVER_MARK

    if SOLVER_MARK in markdown:
        from hcmpc.solvers._docs import render_markdown as solver_options

        markdown = markdown.replace(SOLVER_MARK, solver_options())
    return RESULT_MARK.sub(lambda m: result(*m.groups()), markdown)
