"""Every ``hcmpc`` command's ``--help``: a one-line summary, a description paragraph, examples.

:func:`add_command` registers a subcommand with all three, so no command can
be added without them (``tests/cli/test_cli_help.py`` parses every example).
The backend lists of the help texts are computed from the backends' declared
capabilities (:func:`hcmpc.backends.backends_with`).
"""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Sequence
from typing import Any

from hcmpc.backends import AUX_BACKEND_DEFAULT, BACKEND_DEFAULT, backends_with

#: width of the description paragraph
WIDTH = 79


def add_command(sub: Any, name: str, *, summary: str, description: str,
                examples: Sequence[str]) -> argparse.ArgumentParser:
    """``sub.add_parser(name)`` with its summary, description paragraph and examples."""
    epilog = "examples:\n" + "\n".join(f"  {example}" for example in examples)
    return sub.add_parser(name, help=summary, description=textwrap.fill(description, WIDTH),
                          epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)


def examples_of(parser: argparse.ArgumentParser) -> list[str]:
    """The example command lines of a parser made by :func:`add_command`."""
    lines = (parser.epilog or "").splitlines()[1:]
    return [line.strip() for line in lines if line.strip()]


def backend_help(config_key: str = "backend") -> str:
    """Help of ``--backend``: every backend, and how the default is chosen."""
    return (f"solver backend: {', '.join(backends_with())} (default: the config's [solver] "
            f"{config_key}, else {BACKEND_DEFAULT})")


def aux_backend_help() -> str:
    """Help of ``--aux-backend``: what it is for and how the default is chosen."""
    return ("backend of the auxiliary problems of the certificates (V_M, the tail, other "
            "horizons) (default: the config's [solver] aux_backend, else "
            f"{AUX_BACKEND_DEFAULT})")
