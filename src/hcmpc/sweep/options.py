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
from hcmpc.sweep.recommend import check_target


def _target(name: str, value: Any) -> float | None:
    return check_target(value, name)


@dataclass(frozen=True, kw_only=True)
class SweepOptions(Settings):
    """Settings of one sweep besides its grid and problem.

    Attributes
    ----------
    out : str or Path, optional
        ``FILE.jsonl``: the JSON-lines row store; another name: a JSON document
        with its store beside it (:mod:`hcmpc.sweep.document`; kept as a
        :class:`~pathlib.Path`).
    target_alpha : float in (0, 1], optional
        Certified alpha the recommendation must reach.
    certify : bool
        Compute the certificates (``False``: closed loops only).
    stop_at_convergence : bool
        Stop each closed loop once ``||x|| <= tol``.
    execution : ExecutionOptions
        Where the rows are computed and whether the rows in ``out`` are reused.
    """

    TABLE = "sweep"

    out: Path | None = setting(None, "FILE.jsonl: the row store; other names: a JSON document "
                               "with its store FILE.rows.jsonl beside it", kind="path",
                               toml=False)
    target_alpha: float | None = setting(None, "certified alpha the recommended pair must "
                                         "reach, in (0, 1]", kind="float", parse=_target,
                                         unset="any certified alpha", toml=False)
    certify: bool = setting(True, "compute the certificates (false: closed loops only)",
                            toml=False)
    stop_at_convergence: bool = setting(True, "stop each closed loop once ||x|| <= tol",
                                        toml=False)
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)

    def validate(self) -> None:
        if not isinstance(self.execution, ExecutionOptions):
            raise ConfigError("execution", f"expected ExecutionOptions, got "
                                           f"{type(self.execution).__name__}")

    @classmethod
    def of(cls, *, workers: int | None = None, scheduler: Any = None, resume: bool = True,
           **fields: Any) -> SweepOptions:
        """The options of :func:`~hcmpc.sweep.sweep`'s keywords (``workers=None``: 1)."""
        execution = ExecutionOptions(workers=1 if workers is None else workers,
                                     scheduler=scheduler, resume=resume)
        return cls(execution=execution, **fields)

    @property
    def kind(self) -> str:
        """``serial``, ``process`` or ``dask``."""
        return self.execution.kind
