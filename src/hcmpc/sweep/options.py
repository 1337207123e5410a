"""How a sweep runs, declared once: :class:`SweepOptions` (frozen, keyword-only, validated).

The fields are the keywords of :func:`hcmpc.sweep.sweep` that do not describe
the grid or the problem; the CLI flags map onto them (``--workers`` ->
``workers``, ``--target-alpha`` -> ``target_alpha``, ``--no-resume`` ->
``resume=False``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc._validate import as_int, as_string, describe
from hcmpc.exceptions import ConfigError
from hcmpc.sweep.recommend import check_target

#: executors by name (a ``dask.distributed.Client`` may be given instead)
EXECUTORS = ("auto", "serial", "process", "dask")


@dataclass(frozen=True, kw_only=True)
class SweepOptions:
    """Execution settings of one sweep.

    Attributes
    ----------
    executor : {"auto", "serial", "process", "dask"} or dask.distributed.Client
        ``auto``: ``dask`` when a scheduler is given, else a local process pool
        when more than one worker and more than one row are left, else serial.
        A ``Client`` means ``dask`` on its cluster (it is left open).
    workers : int >= 1, optional
        Local worker processes (default: the CPUs this process may use).
    scheduler : str, optional
        ``tcp://host:port`` or a scheduler file of a Dask cluster.
    out : str or Path, optional
        ``FILE.jsonl``: the JSON-lines row store; another name: a JSON document
        with its store beside it (:mod:`hcmpc.sweep.document`; kept as a
        :class:`~pathlib.Path`).
    target_alpha : float in (0, 1], optional
        Certified alpha the recommendation must reach.
    certify : bool
        Compute the certificates (``False``: closed loops only).
    resume : bool
        Reuse the rows found in ``out``.
    stop_at_convergence : bool
        Stop each closed loop once ``||x|| <= tol``.
    """

    executor: Any = "auto"
    workers: int | None = None
    scheduler: str | None = None
    out: str | Path | None = None
    target_alpha: float | None = None
    certify: bool = True
    resume: bool = True
    stop_at_convergence: bool = True

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)
        if self.executor is None:
            set_("executor", "auto")
        if isinstance(self.executor, str):
            as_string("executor", self.executor, EXECUTORS)
        elif not (hasattr(self.executor, "submit") and hasattr(self.executor, "scatter")):
            raise ConfigError("executor", f"expected one of {', '.join(map(repr, EXECUTORS))} "
                                          f"or a dask.distributed.Client, got "
                                          f"{type(self.executor).__name__}")
        if self.workers is not None:
            set_("workers", as_int("workers", self.workers, 1))
        if self.scheduler is not None:
            if not isinstance(self.scheduler, (str, Path)) or not str(self.scheduler).strip():
                raise ConfigError("scheduler", "expected an address such as tcp://host:8786 or "
                                               f"a scheduler file, got {describe(self.scheduler)}")
            set_("scheduler", str(self.scheduler))
            if self.kind not in ("auto", "dask"):
                raise ConfigError("scheduler", f"a scheduler is for the dask executor, not "
                                               f"{self.kind!r}")
        elif self.kind == "dask" and self.client is None:
            raise ConfigError("scheduler", "the dask executor needs scheduler='tcp://host:port' "
                                           "(or a scheduler file) or executor=Client(...)")
        if self.workers is not None and self.kind == "dask":
            raise ConfigError("workers", "the Dask cluster's own workers run the rows; workers "
                                         "sets the size of the local process pool only: give a "
                                         "scheduler (or a Client) or workers, not both")
        if self.out is not None:
            if not isinstance(self.out, (str, Path)):
                raise ConfigError("out", f"expected a file name, got {describe(self.out)}")
            set_("out", Path(self.out))
        set_("target_alpha", check_target(self.target_alpha))
        for name in ("certify", "resume", "stop_at_convergence"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(name, f"expected True or False, got "
                                        f"{describe(getattr(self, name))}")

    @property
    def client(self) -> Any:
        """The given ``dask.distributed.Client``, or ``None``."""
        return None if isinstance(self.executor, str) else self.executor

    @property
    def kind(self) -> str:
        """The executor's name as given (``auto`` not yet resolved)."""
        if self.client is not None or self.scheduler is not None:
            return "dask" if self.executor in ("auto", "dask") or self.client is not None \
                else str(self.executor)
        return str(self.executor)

    def resolve(self, todo: int, cpus: int) -> tuple[str, int]:
        """The executor that runs ``todo`` rows, and the local worker count."""
        n = cpus if self.workers is None else int(self.workers)
        kind = self.kind
        if kind == "auto":
            kind = "process" if n > 1 and todo > 1 else "serial"
        return kind, n
