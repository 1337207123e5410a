"""The settings of ``hcmpc bench`` (:func:`hcmpc.bench.run`), declared once (:mod:`hcmpc.fields`).

``steps`` is the bench's own: every timed closed loop runs all its steps (no stop
at convergence), 100 by default, unlike the ``[simulation] steps`` of a run.
"""

from __future__ import annotations

from dataclasses import dataclass

from hcmpc.fields import Settings, setting

COMMANDS = ("bench",)


@dataclass(frozen=True, kw_only=True)
class BenchOptions(Settings):
    """How ``hcmpc bench`` times the closed loops.

    Attributes
    ----------
    steps : int >= 2
        Closed-loop steps per timed run (every step runs).
    repeat : int >= 1
        Closed loops per method, interleaved round-robin.
    """

    TABLE = "bench"

    steps: int = setting(100, "closed-loop steps per timed run (every step runs)", ge=2,
                         toml=False, commands=COMMANDS)
    repeat: int = setting(3, "closed loops per method, interleaved", ge=1, toml=False,
                          commands=COMMANDS)
