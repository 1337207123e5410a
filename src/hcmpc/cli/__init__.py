"""The ``hcmpc`` command line (``hcmpc.cli.main:main``)."""

from hcmpc.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
