"""How a sweep runs, declared once: :class:`SweepOptions` (frozen, keyword-only, validated).

The fields are the keywords of :func:`hcmpc.sweep.sweep` that do not describe
the grid or the problem. Where the rows are computed is the shared
:class:`~hcmpc.settings.ExecutionOptions` (``workers``, ``scheduler``,
``resume``: the same declarations, defaults and flags as ``hcmpc certify``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings, setting
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.sweep.grid import parse_horizons
from hcmpc.sweep.recommend import check_target

#: the commands that take these flags
COMMANDS = ("sweep",)


def _target(name: str, value: Any) -> float | None:
    return check_target(value, name)


@dataclass(frozen=True, kw_only=True)
class SweepOptions(Settings):
    """Settings of one sweep besides its problem: the grid, the outputs, the execution.

    Attributes
    ----------
    N, Ntilde : tuple of int
        The horizons of the grid, from an integer, a sequence, a ``range`` or a
        text spec: ``"6:20"`` (ends included), ``"2:10:2"``, ``"5,6,7"``
        (:func:`hcmpc.sweep.grid.parse_horizons`). Pairs outside
        ``N >= 2, 2 <= Ntilde <= N`` are skipped rows.
    out : str or Path, optional
        ``FILE.jsonl``: the JSON-lines row store; another name: a JSON document
        with its store beside it (:mod:`hcmpc.sweep.document`; kept as a
        :class:`~pathlib.Path`).
    target_alpha : float in (0, 1]
        Certified alpha the recommendation must reach (:mod:`hcmpc.sweep.recommend`);
        default ``0.5``: the bound ``J <= V(x0) / alpha`` (eq:clbd) within a factor 2.
    certify : bool
        Compute the certificates (``False``: closed loops only).
    execution : ExecutionOptions
        Where the rows are computed and whether the rows in ``out`` are reused.
    """

    TABLE = "sweep"

    N: tuple[int, ...] = setting(None, "prediction horizons: a:b (both ends included), a:b:step, "
                                 "or a list 5,6,7 (items may be ranges)", kind="object",
                                 nullable=False, parse=parse_horizons, toml=False, flag="--N",
                                 metavar="SPEC", commands=COMMANDS)
    Ntilde: tuple[int, ...] = setting(None, "Ntilde values, as --N; pairs outside "
                                      "2 <= Ntilde <= N are skipped rows", kind="object",
                                      nullable=False, parse=parse_horizons, toml=False,
                                      flag="--Ntilde", metavar="SPEC", commands=COMMANDS)
    out: Path | None = setting(None, "FILE.jsonl: stream the rows to it (JSON lines); other "
                               "names: write one JSON document at the end, streaming rows to "
                               "FILE.rows.jsonl; rerunning reuses the rows found there",
                               kind="path", toml=False, metavar="FILE", unset="no file",
                               commands=COMMANDS)
    target_alpha: float = setting(0.5, "certified alpha the recommended pair must reach, in "
                                  "(0, 1]: J <= V(x0)/alpha (eq:clbd) certifies the "
                                  "closed-loop cost within 1/alpha times V(x0), so the default "
                                  "0.5 quotes J within 2x V(x0); when no pair reaches it, the "
                                  "pair with the largest alpha is shown with a warning",
                                  kind="float", gt=0.0, le=1.0, parse=_target, toml=False,
                                  metavar="A", commands=COMMANDS)
    certify: bool = setting(True, "closed loops only, no certificates", negate=True,
                            unset="certified", toml=False, commands=COMMANDS)
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)

    def validate(self) -> None:
        if not isinstance(self.execution, ExecutionOptions):
            raise ConfigError("execution", f"expected ExecutionOptions, got "
                                           f"{type(self.execution).__name__}")

    @classmethod
    def of(cls, *, workers: int | None = None, scheduler: Any = None,
           resume: bool | None = None, **fields: Any) -> SweepOptions:
        """The options of :func:`~hcmpc.sweep.sweep`'s keywords (``None``: the default)."""
        execution = ExecutionOptions.given(workers=workers, scheduler=scheduler, resume=resume)
        if fields.get("target_alpha", 0.0) is None:  # None: the declared default
            del fields["target_alpha"]
        return cls(execution=execution, **fields)

    @property
    def kind(self) -> str:
        """``serial``, ``process`` or ``dask``."""
        return self.execution.kind
