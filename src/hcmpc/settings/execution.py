"""Where independent work runs (sweep rows, certification work units), declared once.

:class:`ExecutionOptions` is what ``hcmpc certify`` and ``hcmpc sweep`` take
with the same flags, defaults and help: ``--workers``, ``--scheduler``,
``--checkpoint`` and ``--no-resume``. None of it changes a result.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc._validate import describe
from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings, setting

#: the commands that take the execution flags
COMMANDS = ("certify", "sweep", "config")
#: the commands that run work units on workers without a store of their own
PARALLEL = (*COMMANDS, "export")


def _scheduler(name: str, value: Any) -> Any:
    """An address or scheduler file (a string), or a connected ``dask.distributed.Client``."""
    if hasattr(value, "submit"):
        return value
    if not isinstance(value, (str, Path)) or not str(value).strip():
        raise ConfigError(name, "expected an address such as tcp://host:8786 or a scheduler "
                                f"file, got {describe(value)}")
    return str(value)


@dataclass(frozen=True, kw_only=True)
class ExecutionOptions(Settings):
    """How independent work runs (none of it changes a result).

    Attributes
    ----------
    workers : int >= 1
        Local worker processes; 1 computes in this process (no process pool, so
        a script needs no ``if __name__ == "__main__":`` guard).
    scheduler : str or dask.distributed.Client, optional
        ``tcp://host:port`` or a scheduler file of a Dask cluster, or a connected
        ``Client``; the work then runs there (its own workers: not with ``workers``).
    checkpoint : str or Path, optional
        The resumable store every finished work unit is appended to (certify;
        a sweep's store is its ``out``).
    resume : bool
        Reuse the finished work found in the store; records of another run are
        kept, never overwritten.
    """

    TABLE = "execution"

    workers: int = setting(1, "local worker processes (1: in this process); results do not "
                           "depend on it", ge=1, toml=False, metavar="K", commands=PARALLEL)
    scheduler: Any = setting(None, "run on an existing Dask cluster: tcp://host:port or the "
                             "file of 'dask scheduler --scheduler-file' (needs pip install "
                             "'hcmpc[dask]')", kind="object", parse=_scheduler, toml=False,
                             metavar="ADDRESS", unset="none, local processes",
                             commands=PARALLEL)
    checkpoint: Path | None = setting(None, "global method: append every finished work unit "
                                      "to FILE, a resumable store", kind="path", toml=False,
                                      metavar="FILE", commands=("certify",))
    resume: bool = setting(True, "compute everything again, even the work already in the "
                           "store", negate=True, toml=False, unset="reuse it",
                           commands=COMMANDS)

    def validate(self) -> None:
        if self.scheduler is not None and self.workers != 1:
            raise ConfigError("workers", "the Dask cluster's own workers run the work; workers "
                                         "sets the size of the local process pool only: give a "
                                         "scheduler (or a Client) or workers, not both")

    @classmethod
    def given(cls, **given: Any) -> ExecutionOptions:
        """The options of the flags or keywords given (``None``: not given).

        ``workers`` and ``scheduler`` both given is refused even with
        ``workers=1``: the command names what it would ignore.
        """
        given = {k: v for k, v in given.items() if v is not None}
        options = cls(**given)  # each value checked first, the pair after
        if "workers" in given and "scheduler" in given:
            raise ConfigError("workers", "the Dask cluster's own workers run the work; workers "
                                         "sets the size of the local process pool only: give a "
                                         "scheduler or workers, not both")
        return options

    @property
    def kind(self) -> str:
        """``"dask"``, ``"process"`` or ``"serial"``."""
        if self.scheduler is not None:
            return "dask"
        return "process" if self.workers > 1 else "serial"
