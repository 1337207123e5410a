"""What a worker needs to evaluate rows: :class:`SweepSpec` (once) and :class:`Task` (per row).

A spec is frozen and picklable; it travels to local worker processes and to
Dask workers. It describes the problem family either as configuration data
(the parsed TOML with its overrides, re-validated by each worker under the
same trust policy) or as a pickled :class:`~hcmpc.problem.HCMPCProblem`, and
carries the effective settings (backend, closed-loop steps, certificate
options) explicitly, so a worker never reads settings from its own
environment. Its :attr:`~SweepSpec.key` hashes all of that: rows stored
under another key are never reused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from hcmpc.settings.certify import CertifyOptions
from hcmpc.problem import HCMPCProblem

#: environment variables a local worker process takes over from the caller
ENV_PREFIX = "HCMPC_"
#: config tables that hold settings, not the problem (hashed through their effective values)
SETTINGS_TABLES = ("description", "simulation", "solver", "certify")


def _digest(payload: Any) -> str:
    text = json.dumps(payload, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True, kw_only=True, eq=False)
class SweepSpec:
    """The problem family and every setting of one sweep (the same for every row).

    Attributes
    ----------
    config_data : mapping or None
        Parsed TOML configuration (overrides applied); ``None`` when
        ``problem`` is given.
    config_source : str
        Where the configuration came from (for messages).
    base_dir : str or None
        The config file's folder (its module files may be referenced).
    code_dirs, allow_modules : tuple of str
        The trust policy of :func:`~hcmpc.config.load_config`, passed on
        explicitly to every worker.
    allow_solver_options : tuple of str
        Solver options that are not data, allowed by the caller (every
        worker's controller gets them).
    problem : HCMPCProblem or None
        The family, when no configuration data is given.
    backend, aux_backend : str or None
        Solver backends (``None``: the controller's defaults).
    backend_options : mapping
        Options of every solver built.
    steps : int
        Closed-loop steps per row.
    tol : float
        Convergence tolerance of the closed loop.
    warm_start : bool
        Warm-start each closed-loop solve from the shifted previous solution.
    stop_at_convergence : bool
        Stop the closed loop once ``||x|| <= tol``.
    certify : CertifyOptions or None
        Certificate options (``None``: closed loops only).
    limits : mapping
        :func:`hcmpc.limits.current` of the caller, applied by every worker.
    env : mapping
        The caller's ``HCMPC_*`` environment variables (kernel cache folder,
        limits), applied by local worker processes only (a Dask worker on
        another machine keeps its own).
    log_level : int
        Level of the ``hcmpc`` logger in local worker processes.
    """

    config_data: Mapping[str, Any] | None = None
    config_source: str = "<problem>"
    base_dir: str | None = None
    code_dirs: tuple[str, ...] = ()
    allow_modules: tuple[str, ...] = ()
    allow_solver_options: tuple[str, ...] = ()
    problem: HCMPCProblem | None = None
    backend: str | None = None
    aux_backend: str | None = None
    backend_options: Mapping[str, Any] = field(default_factory=dict)
    steps: int = 200
    tol: float = 1e-6
    warm_start: bool = True
    stop_at_convergence: bool = True
    certify: CertifyOptions | None = None
    limits: Mapping[str, Any] = field(default_factory=dict)
    env: Mapping[str, str] = field(default_factory=dict)
    log_level: int = logging.WARNING

    @property
    def mode(self) -> str:
        """The certificate mode, or ``"none"`` for closed loops only."""
        return "none" if self.certify is None else self.certify.mode

    def problem_digest(self) -> str:
        """SHA-256 of the problem description (configuration data or pickled problem).

        The config's settings tables are left out: their effective values are
        hashed on their own (:attr:`key`), so a flag and the same value written in
        the file give the same rows.
        """
        if self.config_data is not None:
            return _digest({"config": {k: v for k, v in self.config_data.items()
                                       if k not in SETTINGS_TABLES}})
        return hashlib.sha256(pickle.dumps(self.problem, protocol=4)).hexdigest()

    @property
    def key(self) -> str:
        """Hash of everything a row's result depends on besides ``(N, Ntilde, x0)``."""
        cached = self.__dict__.get("_key")
        if cached is None:
            from hcmpc._version import __version__

            cached = _digest({
                "hcmpc": __version__, "problem": self.problem_digest(),
                "backend": self.backend, "aux_backend": self.aux_backend,
                "backend_options": dict(self.backend_options), "steps": self.steps,
                "tol": self.tol, "warm_start": self.warm_start,
                "stop_at_convergence": self.stop_at_convergence,
                "certify": None if self.certify is None else self.certify.to_dict(),
            })[:32]
            object.__setattr__(self, "_key", cached)
        return cached

    def task(self, N: int, Ntilde: int, x0: tuple[float, ...]) -> Task:
        """The work unit of one row."""
        key = _digest([self.key, N, Ntilde, [repr(v) for v in x0], self.mode])[:24]
        return Task(N=N, Ntilde=Ntilde, x0=x0, key=key)


def caller_environment() -> dict[str, str]:
    """The ``HCMPC_*`` variables of this process (for local workers)."""
    return {k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIX)}


def caller_limits() -> dict[str, Any]:
    """The limits in force here, as keywords of :func:`hcmpc.limits.using`."""
    from hcmpc import limits

    return asdict(limits.current())


@dataclass(frozen=True, kw_only=True)
class Task:
    """One row to compute: a pair ``(N, Ntilde)`` at one initial state.

    Attributes
    ----------
    N, Ntilde : int
    x0 : tuple of float
    key : str
        Identity of the row: ``(N, Ntilde, x0, mode)`` and the spec's key.
    """

    N: int
    Ntilde: int
    x0: tuple[float, ...]
    key: str
