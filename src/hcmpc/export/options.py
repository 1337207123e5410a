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
    max_iter : int or None
        Nonlinear exports: SQP iterations per step (``None``: the ``sqp``
        backend's limit).
    time_budget : float
        Nonlinear exports: seconds per step (0: none).
    """

    TABLE = "export"

    out: Path = setting(None, "folder of the sources", kind="path", nullable=False, toml=False,
                        metavar="DIR", commands=COMMANDS)
    verify: bool = setting(True, "write the sources only: no compilation, verification or "
                           "certificates", negate=True, toml=False, unset="verified",
                           commands=COMMANDS)
    max_iter: int | None = setting(None, "nonlinear exports: the SQP's iteration cap per step "
                                   "(HCMPC_MAX_ITERATIONS beyond it)", kind="int", ge=0,
                                   le=10000, toml=False, unset="the sqp backend's max_iter",
                                   metavar="K", commands=COMMANDS)
    time_budget: float = setting(0.0, "nonlinear exports: seconds per step, checked before each "
                                 "SQP iteration (HCMPC_TIME_LIMIT beyond it; 0: none)", ge=0.0,
                                 toml=False, metavar="S", commands=COMMANDS)
