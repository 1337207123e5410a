"""MkDocs hooks: pages generated from code, so they cannot drift from it.

``<!-- hcmpc:config-reference -->`` becomes the configuration reference
(:func:`hcmpc.config.reference.render_markdown`, from the schema code) and
``<!-- hcmpc:cli-reference -->`` the ``--help`` of every ``hcmpc`` command.
"""

from __future__ import annotations

import argparse
from typing import Any

CONFIG_MARK = "<!-- hcmpc:config-reference -->"
CLI_MARK = "<!-- hcmpc:cli-reference -->"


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
    return markdown
