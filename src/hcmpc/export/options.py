"""The settings of ``hcmpc export`` beyond the run's own, declared once (:mod:`hcmpc.fields`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hcmpc.fields import Settings, setting

COMMANDS = ("export",)


@dataclass(frozen=True, kw_only=True)
class ExportOptions(Settings):
    """Where ``hcmpc export`` writes and whether it verifies.

    Attributes
    ----------
    out : Path
        The folder of the sources (required).
    verify : bool
        Compile the library, run the same closed loops in C and Python and
        certify the controller for the README.
    """

    TABLE = "export"

    out: Path = setting(None, "folder of the sources", kind="path", nullable=False, toml=False,
                        metavar="DIR", commands=COMMANDS)
    verify: bool = setting(True, "write the sources only: no compilation, verification or "
                           "certificates", negate=True, toml=False, unset="verified",
                           commands=COMMANDS)
