"""One run, described once: :class:`RunSpec` (the problem and every setting it runs with).

A :class:`RunSpec` is what ``hcmpc simulate``, ``certify``, ``sweep`` and
``export`` run, and what :func:`hcmpc.sweep.sweep` hands to its workers. It is
frozen and picklable, and it holds

- the problem description: the parsed configuration data it came from (the
  raw TOML with its overrides applied, the file it came from, the file's
  folder and the trust policy its ``"module:function"`` references resolve
  under), and/or the problem object itself (an
  :class:`~hcmpc.problem.HCMPCProblem`, or the
  :class:`~hcmpc.problem.OptimalControlProblem` of a K-segment ``[[schedule]]``
  configuration);
- every settings object (:mod:`hcmpc.settings`): horizons, simulation, solver,
  certificate options (``None``: no certificates) and execution options;
- where each setting's value came from (:attr:`RunSpec.sources`).

:attr:`RunSpec.key` is the one hash of a run: everything a result depends on
(hcmpc's version, the problem, backends, solver options, the closed loop's
settings and the certificate options), nothing that does not (execution
options, the worker environment, allowed solver options, where the settings
came from). :meth:`RunSpec.controller` is the one place a controller is built
from settings.

When a spec with configuration data is pickled (sent to a worker process or
a Dask worker), its problem object stays behind: the worker validates the
data again, once, under the same trust policy (a problem whose functions come
from a config's module files cannot always be pickled).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import pickle
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hcmpc.controller import HCMPC, MPC, SolverCache
from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.settings import PROBLEM, RUN
from hcmpc.settings.certify import CertifyOptions
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.settings.plant import DisturbanceSettings, MeasurementSettings
from hcmpc.settings.run import HorizonSettings, SimulationSettings, SolverSettings

#: config tables that hold settings, not the problem (hashed through their effective values);
#: ``[horizon]`` describes the problem itself
SETTINGS_TABLES = ("description", *(cls.TABLE for cls in RUN if cls is not HorizonSettings))
#: where a setting's value came from
SOURCES = ("default", "file", "override")
#: environment variables a local worker process takes over from the caller
ENV_PREFIX = "HCMPC_"


def digest(payload: Any) -> str:
    """SHA-256 of ``payload`` as canonical JSON (``repr`` of what JSON cannot write)."""
    text = json.dumps(payload, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class WorkerEnvironment:
    """What a worker process takes over from its caller (none of it changes a result).

    Attributes
    ----------
    limits : mapping
        :func:`hcmpc.limits.current` of the caller, as keywords of
        :func:`hcmpc.limits.using`, applied by every worker.
    env : mapping
        The caller's ``HCMPC_*`` environment variables (kernel cache folder,
        limits), applied by local worker processes only (a Dask worker on
        another machine keeps its own).
    log_level : int
        Level of the ``hcmpc`` logger in local worker processes.
    """

    limits: Mapping[str, Any] = field(default_factory=dict)
    env: Mapping[str, str] = field(default_factory=dict)
    log_level: int = logging.WARNING

    @classmethod
    def of_caller(cls) -> WorkerEnvironment:
        """The limits, ``HCMPC_*`` variables and log level of this process."""
        from hcmpc import limits

        return cls(limits=asdict(limits.current()),
                   env={k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIX)},
                   log_level=logging.getLogger("hcmpc").getEffectiveLevel())


@dataclass(frozen=True, kw_only=True, eq=False)
class RunSpec:
    """The problem and every setting of one run (or of every row of a sweep).

    Attributes
    ----------
    config_data : mapping or None
        The parsed TOML configuration (overrides applied); ``None`` for a spec
        made from a problem object.
    source : str
        Where the configuration came from: a path, ``"<dict>"``, or
        ``"<problem>"`` for a problem object.
    base_dir : str or None
        The config file's folder (its module files may be referenced).
    code_dirs, allow_modules : tuple of str
        The trust policy the configuration was validated under
        (:class:`~hcmpc.config._imports.CodePolicy`), applied again wherever
        the data is validated again.
    allow_solver_options : tuple of str
        Solver options that are not data, allowed by the caller (not by the
        file); every controller :meth:`controller` builds gets them.
    problem : HCMPCProblem, OptimalControlProblem or None
        The problem: the HC-MPC family, or the problem of a K-segment
        ``[[schedule]]`` configuration; ``None`` until validated again from
        ``config_data`` (after pickling; see :attr:`family`).
    horizon : HorizonSettings
        The horizons (``N``, ``Ntilde`` of the problem; ``None`` for a schedule).
    simulation : SimulationSettings
    solver : SolverSettings
    certify : CertifyOptions or None
        The ``[certify]`` options; ``None``: no certificates (closed loops only).
    disturbance : DisturbanceSettings
        The additive process disturbance of the closed loop's plant (none by default).
    measurement : MeasurementSettings
        The noise on the state the controller reads (exact by default).
    execution : ExecutionOptions
        Where independent work runs (not part of :attr:`key`).
    environment : WorkerEnvironment
        What worker processes take over from the caller (not part of :attr:`key`).
    sources : mapping of str to str
        Dotted field (``"simulation.steps"``) -> ``"default"``, ``"file"`` (the
        key is in the configuration) or ``"override"`` (given in ``overrides``,
        which the CLI fills from its flags), for every field of
        :data:`hcmpc.settings.RUN` (not part of :attr:`key`).
    reparse : callable, optional
        ``reparse(run) -> problem``: validates ``config_data`` again where the
        problem object was left behind (a worker's pickled copy). The config
        loader sets it to :func:`hcmpc.config._loader.family_of` (referenced by name
        when pickled, so this module needs no import of the loader).
    """

    config_data: Mapping[str, Any] | None = None
    source: str = "<problem>"
    base_dir: str | None = None
    code_dirs: tuple[str, ...] = ()
    allow_modules: tuple[str, ...] = ()
    allow_solver_options: tuple[str, ...] = ()
    problem: HCMPCProblem | OptimalControlProblem | None = None
    horizon: HorizonSettings = field(default_factory=HorizonSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)
    certify: CertifyOptions | None = None
    disturbance: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    measurement: MeasurementSettings = field(default_factory=MeasurementSettings)
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)
    environment: WorkerEnvironment = field(default_factory=WorkerEnvironment)
    sources: Mapping[str, str] = field(default_factory=dict)
    reparse: Callable[[RunSpec], HCMPCProblem | OptimalControlProblem] | None = None

    def __post_init__(self) -> None:
        if self.config_data is None and self.problem is None:
            raise ConfigError("problem", "a RunSpec needs config_data or a problem")
        if self.problem is not None and not isinstance(self.problem, (HCMPCProblem,
                                                                      OptimalControlProblem)):
            raise ConfigError("problem", "expected an HCMPCProblem or an OptimalControlProblem, "
                                         f"got {type(self.problem).__name__}")
        if not self.sources:
            object.__setattr__(self, "sources", {
                f.key: "default" for cls in RUN for f in cls.declared()})

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def of_problem(cls, problem: HCMPCProblem | OptimalControlProblem,
                   **settings: Any) -> RunSpec:
        """A spec of a problem object with ``settings`` (the fields of :class:`RunSpec`)."""
        if isinstance(problem, HCMPCProblem) and "horizon" not in settings:
            settings["horizon"] = HorizonSettings(N=problem.N, Ntilde=problem.Ntilde)
        return cls(problem=problem, **settings)

    @classmethod
    def of_controller(cls, controller: HCMPC, **settings: Any) -> RunSpec:
        """A spec of a controller's problem, backends and solver options."""
        solver = SolverSettings(backend=controller.backend, aux_backend=controller.aux_backend,
                                options=dict(controller.options))
        allowed = tuple(sorted(controller.allow_solver_options))
        return cls.of_problem(controller.problem, solver=solver,
                              **{"allow_solver_options": allowed, **settings})

    def replace(self, **changes: Any) -> RunSpec:
        """A copy with ``changes`` (fields of :class:`RunSpec`); the problem object is kept."""
        out = dataclasses.replace(self, **changes)
        if "problem" not in changes and "config_data" not in changes:
            resolved = self.__dict__.get("_family")
            if resolved is not None:
                out.__dict__["_family"] = resolved
        return out

    # -- the problem ----------------------------------------------------------------------
    @property
    def family(self) -> HCMPCProblem | OptimalControlProblem:
        """The problem object: :attr:`problem`, else ``config_data`` validated (once per object)."""
        if self.problem is not None:
            return self.problem
        resolved = self.__dict__.get("_family")
        if resolved is None:
            if self.reparse is None:
                raise ConfigError("problem", "a RunSpec needs its problem, or config data with "
                                             "the loader that validates it (reparse)")
            resolved = self.__dict__["_family"] = self.reparse(self)
        return resolved

    @property
    def is_hc(self) -> bool:
        """Whether the problem is the two-horizon HC-MPC family (not a K-segment schedule)."""
        return isinstance(self.family, HCMPCProblem)

    @property
    def hc_problem(self) -> HCMPCProblem | None:
        """The HC-MPC family, or ``None`` for a K-segment schedule."""
        family = self.family
        return family if isinstance(family, HCMPCProblem) else None

    # -- settings -------------------------------------------------------------------------
    @property
    def mode(self) -> str:
        """The certificate mode, or ``"none"`` for closed loops only."""
        return "none" if self.certify is None else self.certify.mode

    @property
    def certify_options(self) -> CertifyOptions | None:
        """The certificate options in effect: ``certify`` with the run's steps where none is set."""
        return None if self.certify is None else self.certify.with_steps(self.simulation.steps)

    def settings_dict(self) -> dict[str, Any]:
        """``{"simulation": ..., "solver": ..., "certify": ..., "disturbance": ...,
        "measurement": ...}``, JSON-ready (the settings in effect)."""
        opts = self.certify_options
        return {"simulation": _plain(self.simulation.to_dict()),
                "solver": _plain(self.solver.to_dict()),
                "certify": None if opts is None else _plain(opts.to_dict()),
                "disturbance": self.disturbance.to_dict(),
                "measurement": self.measurement.to_dict()}

    # -- the run's identity ---------------------------------------------------------------
    def problem_digest(self) -> str:
        """SHA-256 of the problem description (configuration data or pickled problem).

        The config's settings tables are left out: their effective values are
        hashed on their own (:attr:`key`), so a flag and the same value written in
        the file give the same key.
        """
        if self.config_data is not None:
            return digest({"config": {k: v for k, v in self.config_data.items()
                                      if k not in SETTINGS_TABLES}})
        return hashlib.sha256(pickle.dumps(self.problem, protocol=4)).hexdigest()

    @property
    def key(self) -> str:
        """Hash of everything a result depends on (besides a sweep row's ``(N, Ntilde, x0)``)."""
        cached = self.__dict__.get("_key")
        if cached is None:
            from hcmpc._version import __version__

            opts = self.certify_options
            # every declared field of the closed loop and the solver, from the declarations
            # (x0 is a row's own: it enters the row's key, not the run's)
            cached = digest({
                "hcmpc": __version__, "problem": self.problem_digest(),
                "simulation": {k: v for k, v in self.simulation.to_dict().items() if k != "x0"},
                "solver": self.solver.to_dict(),
                "certify": None if opts is None else opts.to_dict(),
                "disturbance": self.disturbance.to_dict(),
                "measurement": self.measurement.to_dict(),
            })[:32]
            self.__dict__["_key"] = cached
        return cached

    # -- the controller -------------------------------------------------------------------
    def controller(self, N: int | None = None, Ntilde: int | None = None,
                   cache: SolverCache | None = None) -> HCMPC | MPC:
        """The controller of this run: :class:`HCMPC` (at ``(N, Ntilde)`` when given) or :class:`MPC`.

        Backend, solver options, auxiliary backend and the allowed solver
        options come from the spec; ``cache`` shares built solvers with other
        controllers of the family (HC-MPC only).
        """
        family = self.family
        solver = self.solver
        if isinstance(family, HCMPCProblem):
            if N is not None or Ntilde is not None:
                family = family.with_horizons(family.N if N is None else N,
                                              family.Ntilde if Ntilde is None else Ntilde)
            return HCMPC(family, backend=solver.backend, options=solver.options or None,
                         aux_backend=solver.aux_backend, cache=cache,
                         allow_solver_options=self.allow_solver_options)
        if N is not None or Ntilde is not None:
            raise ConfigError("schedule", "horizons (N, Ntilde) need the two-horizon form "
                                          "([horizon] N, Ntilde); this config uses a K-segment "
                                          "[[schedule]]")
        return MPC(family, solver.backend, solver.options or None,
                   allow_solver_options=self.allow_solver_options)

    # -- pickling -------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        self.key  # noqa: B018 - computed here, so that the key travels unchanged
        state = dict(self.__dict__)
        state.pop("_family", None)
        if self.config_data is not None:  # validated again where it is used
            state["problem"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    """Settings values as JSON values (arrays as lists)."""
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in values.items()}


def sources_of(data: Mapping[str, Any],
               overrides: Mapping[str, Mapping[str, Any]] | None) -> dict[str, str]:
    """Where each setting's value came from: ``override``, ``file`` or ``default``.

    ``data`` is the configuration as written (before ``overrides``); an
    override whose value is ``None`` is no override.
    """
    out: dict[str, str] = {}
    given = overrides or {}
    data = data if isinstance(data, Mapping) else {}  # not a table: the loader says so
    for cls in (*RUN, *PROBLEM):
        table = data.get(cls.TABLE)
        table = table if isinstance(table, Mapping) else {}
        for f in cls.declared():
            values = given.get(cls.TABLE)
            if isinstance(values, Mapping) and values.get(f.name) is not None:
                out[f.key] = "override"
            elif f.name in table:
                out[f.key] = "file"
            else:
                out[f.key] = "default"
    return out
