"""Top level of the configuration: files, built-in configs, overrides, assembly."""

from __future__ import annotations

import copy
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.settings.certify import CertifyOptions
from hcmpc.config import schema
from hcmpc.config._fields import (
    Table,
    as_string,
    as_vector,
    describe,
    did_you_mean,
    fields_as,
    join,
    write_key,
)
from hcmpc.config._files import builtin_configs, resolve_config_path
from hcmpc.config._imports import CodePolicy, code_policy
from hcmpc.config._models import (options_table, parse_cost, parse_inputs, parse_model,
                                  parse_noise, parse_plant)
from hcmpc.config._sets import DOMAIN, SetBuilder
from hcmpc.config._target import tracked_config
from hcmpc.config._toml import read_toml
from hcmpc.runspec import RunSpec, sources_of
from hcmpc.settings.plant import DisturbanceSettings, MeasurementSettings
from hcmpc.settings.run import HorizonSettings, SimulationSettings, SolverSettings
from hcmpc.exceptions import BackendUnavailableError, ConfigError
from hcmpc.models import Dynamics
from hcmpc.problem import HCMPCProblem, OptimalControlProblem
from hcmpc.sets import ConstraintSchedule, Segment
from hcmpc.sets.schedule import check_hc_horizons
from hcmpc.sets.soft import HARD
from hcmpc.solvers import backend_names, get_backend
from hcmpc.solvers.options import allowed_names

log = logging.getLogger(__name__)

#: keys of the document root (declared in :mod:`hcmpc.config.schema`)
TOP_LEVEL_KEYS = schema.TOP_LEVEL_KEYS
#: Python argument of :class:`HCMPCProblem` -> TOML field, for its errors
_PROBLEM_FIELDS = {"X1": "sets.X1", "X2": "sets.X2", "N": "horizon.N", "Ntilde": "horizon.Ntilde",
                   "dynamics": "model", "cost": "cost", "inputs": "inputs"}


@dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration.

    Attributes
    ----------
    run : RunSpec
        The problem and every setting of the run the configuration describes
        (:mod:`hcmpc.runspec`): its controller is ``run.controller()``, its
        hash ``run.key``, where each setting came from ``run.sources``.
    ocp : OptimalControlProblem
        The problem solved at every closed-loop step: ``problem.hc()`` or the
        ``[[schedule]]`` problem.
    model_kind : str
        ``[model] kind``.
    description : str
    state_names, input_names : tuple of str or None
        ``[model] states`` and ``inputs`` (figure labels; None: ``x[i]``, ``u[j]``).
    plant : Dynamics or None
        ``[plant]``: the system the closed loop simulates, when it is not the
        model (the same keys as ``[model]``; its ``nx`` and ``nu`` are the model's).
    """

    run: RunSpec
    ocp: OptimalControlProblem
    model_kind: str
    description: str = ""
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None
    plant: Dynamics | None = None

    @property
    def problem(self) -> HCMPCProblem | None:
        """The HC-MPC family (``None`` for a K-segment ``[[schedule]]`` config)."""
        return self.run.hc_problem

    @property
    def simulation(self) -> SimulationSettings:
        return self.run.simulation

    @property
    def solver(self) -> SolverSettings:
        return self.run.solver

    @property
    def certify(self) -> CertifyOptions:
        """The ``[certify]`` options as configured (``steps`` may be unset)."""
        assert self.run.certify is not None
        return self.run.certify

    @property
    def source(self) -> str:
        """Where the configuration came from (a path or ``"<dict>"``)."""
        return self.run.source

    @property
    def allow_solver_options(self) -> tuple[str, ...]:
        """Solver options that are not data, allowed by the caller of :func:`load_config`."""
        return self.run.allow_solver_options

    @property
    def is_hc(self) -> bool:
        """Whether this is the two-horizon HC-MPC problem eq:VN_Ntilde."""
        return self.problem is not None

    @property
    def N(self) -> int:
        return self.ocp.N

    def loop(self) -> dict[str, Any]:
        """The keywords of :func:`hcmpc.simulate` (and :func:`hcmpc.certify`) that run the
        closed loop on ``[plant]`` with ``[disturbance]`` and ``[measurement]``: only those
        the config sets (none for the nominal loop)."""
        given = {"plant": self.plant,
                 "disturbance": self.run.disturbance if self.run.disturbance.distribution
                 else None,
                 "measurement": self.run.measurement if self.run.measurement.std else None}
        return {k: v for k, v in given.items() if v is not None}

    @property
    def Ntilde(self) -> int | None:
        return self.problem.Ntilde if self.problem is not None else None


def apply_overrides(data: Mapping[str, Any],
                    overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """A copy of the raw configuration with values written into its tables.

    ``overrides`` maps a table name to ``{key: value}``; ``None`` values are
    skipped. The values are validated like the file's own (the command-line
    flag ``--N 7`` becomes ``{"horizon": {"N": 7}}`` and is reported as
    ``horizon.N`` when invalid).
    """
    out = copy.deepcopy(dict(data))
    for section, values in overrides.items():
        for key, value in values.items():
            if value is None:
                continue
            write_key(out, section, key, value)
    return out


def load_config(spec: str | Path,
                overrides: Mapping[str, Mapping[str, Any]] | None = None, *,
                code_dirs: Sequence[str | Path] = (),
                allow_modules: Sequence[str] = (),
                allow_solver_options: Sequence[str] = ()) -> Config:
    """Read, validate and build a configuration file (or built-in config name).

    Parameters
    ----------
    spec : str or Path
        A TOML file, or the name of a built-in config (``"scalar"``; see
        :func:`resolve_config_path` for which wins when both exist).
    overrides : mapping, optional
        Table -> ``{key: value}`` replacing the file's values (see
        :func:`apply_overrides`), e.g. ``{"horizon": {"N": 7}}``.
    code_dirs : sequence of str or Path
        Folders besides the config's own from which ``"module:function"``
        references may load module files (the CLI's ``--code-dir``).
    allow_modules : sequence of str
        Importable modules references may name (the CLI's ``--allow-module``);
        by default none: a config cannot reach the standard library or an
        installed package (see :mod:`hcmpc.config._imports`).
    allow_solver_options : sequence of str
        ``[solver.options]`` names that are not data (``"ipopt.linear_solver"``
        with an HSL solver, ``"ipopt.output_file"``) the controller may use
        anyway (the CLI's ``--allow-solver-option``; see
        :mod:`hcmpc.solvers.options`); by default they are refused.
    """
    path = resolve_config_path(spec)
    return parse_config(read_toml(path), overrides, source=str(path),
                        base_dir=path.resolve().parent, code_dirs=code_dirs,
                        allow_modules=allow_modules, allow_solver_options=allow_solver_options)


# -- assembly -----------------------------------------------------------------
def parse_config(data: Mapping[str, Any],
                 overrides: Mapping[str, Mapping[str, Any]] | None = None, *,
                 source: str = "<dict>", base_dir: Path | None = None,
                 code_dirs: Sequence[str | Path] = (), allow_modules: Sequence[str] = (),
                 allow_solver_options: Sequence[str] = ()) -> Config:
    """Validate a configuration given as nested dicts (the parsed TOML).

    ``overrides`` replace values of ``data`` (:func:`apply_overrides`); the
    config's :attr:`~hcmpc.runspec.RunSpec.sources` tell them from the values
    written in ``data`` and from the defaults. ``base_dir`` (the config
    file's folder), ``code_dirs`` and ``allow_modules`` say where
    ``"module:function"`` references may resolve
    (:class:`~hcmpc.config._imports.CodePolicy`, joined with any enclosing
    :func:`~hcmpc.config._imports.code_policy`; the joined policy is the
    run's); with none of them a reference is an error.
    ``allow_solver_options`` as in :func:`load_config`.

    Raises
    ------
    ConfigError
        For every invalid entry, naming its dotted field.
    """
    trusted = tuple(sorted(allowed_names(allow_solver_options)))
    sources = sources_of(data, overrides)
    if isinstance(data, Mapping):  # a copy: the run's data stays as it is (else: refused below)
        data = apply_overrides(data, overrides or {})
    with code_policy(CodePolicy.make(code_dirs, allow_modules)) as policy:
        run = {"config_data": data, "source": source,
               "base_dir": None if base_dir is None else str(base_dir),
               "code_dirs": tuple(str(d) for d in policy.code_dirs),
               "allow_modules": tuple(policy.allow_modules),
               "allow_solver_options": trusted, "sources": sources, "reparse": family_of}
        return tracked_config(_parse_config(data, run, base_dir))  # [target], [cost] S


def _parse_config(data: Mapping[str, Any], run: dict[str, Any],
                  base_dir: Path | None) -> Config:
    root = Table(data, "", TOP_LEVEL_KEYS)
    description = root.string("description", default="")
    model_t = root.table("model", required=True)
    assert model_t is not None
    part = parse_model(model_t, base_dir)
    nx, nu = part.dynamics.nx, part.dynamics.nu
    base = part.base
    cost = parse_cost(root.table("cost"), nx, nu, base.cost if base else None, base_dir)
    inputs = parse_inputs(root.table("inputs"), nu, base.inputs if base else None)
    predefined = {"X1": base.X1, "X2": base.X2} if base is not None else {}
    builder = SetBuilder(root.table("sets"), nx, predefined, base_dir,
                         dynamics=part.dynamics, inputs=inputs)

    problem: HCMPCProblem | None = None
    if "schedule" in root:
        if "horizon" in root:
            raise ConfigError(
                "horizon",
                "a config with [[schedule]] takes its horizon from the segment lengths; remove "
                "[horizon] (and do not pass --N/--Ntilde)",
            )
        schedule = parse_schedule(root.raw("schedule"), builder)
        with fields_as({"N": "schedule"}):
            ocp = OptimalControlProblem(part.dynamics, cost, inputs, schedule)
    else:
        horizon = root.table("horizon", schema.keys("horizon")) or Table({}, "horizon")
        N = horizon.integer("N", **({"default": base.N} if base else {}))
        Ntilde = horizon.integer("Ntilde", **({"default": base.Ntilde} if base else {}))
        with fields_as(_PROBLEM_FIELDS):
            check_hc_horizons(N, Ntilde)
        if not builder.defines("X1"):
            raise ConfigError("sets.X1", "missing required set [sets.X1] (the near-term set)")
        X1 = builder.named("X1", "sets.X1")
        if X1 is None:
            raise ConfigError("sets.X1", f"X1 must be a constraint, not {DOMAIN!r}")
        X2 = builder.named("X2", "sets.X2") if builder.defines("X2") else None
        with fields_as(_PROBLEM_FIELDS):
            problem = HCMPCProblem(part.dynamics, cost, inputs, X1, X2, N, Ntilde,
                                   soft_X1=builder.soft_of("X1"),
                                   soft_X2=builder.soft_of("X2") if X2 is not None else HARD)
            ocp = problem.hc()
    for name in builder.names():  # report errors in sets nothing refers to, too
        builder.named(name, join("sets", name))

    horizons = (HorizonSettings() if problem is None else
                HorizonSettings(N=problem.N, Ntilde=problem.Ntilde))
    spec = RunSpec(problem=problem if problem is not None else ocp, horizon=horizons,
                   simulation=parse_simulation(root.table("simulation"), nx, part.x0),
                   solver=parse_solver(root.table("solver")),
                   certify=parse_certify(root.table("certify")),
                   disturbance=parse_noise(DisturbanceSettings, root.table("disturbance"), nx),
                   measurement=parse_noise(MeasurementSettings, root.table("measurement"), nx),
                   **run)
    return Config(
        run=spec,
        ocp=ocp,
        model_kind=part.kind,
        description=description,
        state_names=part.state_names,
        input_names=part.input_names,
        plant=parse_plant(root.table("plant"), part.dynamics, base_dir),
    )


def family_of(run: RunSpec) -> HCMPCProblem | OptimalControlProblem:
    """The problem of a run's configuration data, validated again under the run's trust policy.

    What a worker's copy of a :class:`~hcmpc.runspec.RunSpec` calls (its ``reparse``): the
    problem object is not pickled, the data is.
    """
    base_dir = None if run.base_dir is None else Path(run.base_dir)
    cfg = parse_config(run.config_data or {}, source=run.source, base_dir=base_dir,
                       code_dirs=run.code_dirs, allow_modules=run.allow_modules)
    return cfg.run.family


def parse_schedule(raw: Any, builder: SetBuilder) -> ConstraintSchedule:
    """``[[schedule]]``: segments ``set = NAME, length = L`` covering ``x_1 .. x_N`` in order."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            "schedule", "expected a non-empty array of tables ([[schedule]] set = ..., length = ...), "
            f"got {describe(raw)}",
        )
    segments = []
    for i, item in enumerate(raw):
        t = Table(item, join("schedule", i), schema.keys("schedule"))
        length = t.integer("length", minimum=1)
        set_value = t.raw("set")
        constraint = builder.build(set_value, t.field("set"))
        default_label = set_value if isinstance(set_value, str) else f"segment{i}"
        label = t.string("label", default=default_label)
        soft = builder.soft_of(set_value) if isinstance(set_value, str) else HARD
        segments.append(Segment(constraint, length, label, soft.weight))
    name = "MCH(" + ", ".join(f"{s.label}:{s.length}" for s in segments) + ")"
    return ConstraintSchedule(tuple(segments), name=name)


def parse_simulation(t: Table | None, nx: int, default_x0: np.ndarray | None) -> SimulationSettings:
    """``[simulation]``: the fields of :class:`~hcmpc.settings.SimulationSettings`."""
    data = {} if t is None else t.data
    if "x0" in data:  # sized by the model: checked here, where nx is known
        as_vector("simulation.x0", data["x0"], size=nx, what=f" (one per state, nx = {nx})")
    return SimulationSettings.from_table(data, extra={"x0": default_x0})


def _backend_hint(name: str) -> str:
    """How to install backend ``name`` (and whether it is missing now)."""
    try:
        return get_backend(name).install_hint or "installed"
    except BackendUnavailableError as err:
        text = str(err)
        marker = "install it with: "
        return "not installed: " + (text.split(marker, 1)[1] if marker in text else text)


def check_backend(field: str, name: Any) -> str:
    """A registered backend name; otherwise list the available ones and what they need."""
    name = as_string(field, name)
    known = backend_names()
    if name not in known:
        hints = ", ".join(f"{b} ({_backend_hint(b)})" for b in known)
        raise ConfigError(
            field,
            f"unknown backend {name!r}{did_you_mean(name, known)}; available backends: {hints}",
        )
    return name


def parse_solver(t: Table | None) -> SolverSettings:
    """``[solver]``: the fields of :class:`~hcmpc.settings.SolverSettings`, backends checked."""
    data = {} if t is None else dict(t.data)
    solver = SolverSettings.from_table({k: v for k, v in data.items() if k != "options"})
    for key in ("backend", "aux_backend"):
        if getattr(solver, key) is not None:
            check_backend(f"solver.{key}", getattr(solver, key))
    options = options_table(t.table("options")) if t is not None else {}
    return solver.replace(options=options)


def parse_certify(t: Table | None) -> CertifyOptions:
    """``[certify]``: the fields of :class:`~hcmpc.settings.CertifyOptions`."""
    return CertifyOptions.from_table(None if t is None else t.data)
