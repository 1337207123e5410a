"""Errors that name what the user typed: the flag when a value came from one.

The library names Python arguments (``x0``, ``N``, ``steps``), the config
loader TOML fields (``simulation.x0``, ``horizon.N``). A command-line value is
written into the raw config before it is loaded (``--N 7`` becomes
``{"horizon": {"N": 7}}``); when such a value is invalid, the error is
reported under the flag (``--N``), not under a field the user never wrote.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from hcmpc.cli._fieldflags import flag_names, keywords
from hcmpc.config import Config, load_config
from hcmpc.config._fields import fields_as, rename_field
from hcmpc.exceptions import ConfigError

#: dotted TOML field -> its flag (``certify.baseline`` -> ``--no-baseline``), from the declarations
FLAGS = flag_names()
#: Python argument of the library -> ``(table, key)`` of the config it comes from
PYTHON_FIELDS = {"x0": ("simulation", "x0"), "steps": ("simulation", "steps"),
                 "N": ("horizon", "N"), "Ntilde": ("horizon", "Ntilde"),
                 "sigma": ("certify", "sigma")}


def flag_name(table: str, key: str) -> str:
    """The flag that overrides ``[table] key`` (``--aux-backend`` for ``solver.aux_backend``)."""
    return FLAGS.get(f"{table}.{key}", "--" + key.replace("_", "-"))


def flag_fields(overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, str]:
    """Dotted field -> flag, for every value the command line set (not ``None``)."""
    out: dict[str, str] = {}
    for table, values in overrides.items():
        for key, value in values.items():
            if value is not None:
                out[f"{table}.{key}"] = flag_name(table, key)
    return out


def field_for(python_name: str, overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """How to name a library argument (``x0``): its flag when given, else its TOML field."""
    table, key = PYTHON_FIELDS.get(python_name, ("", python_name))
    if not table:
        return python_name
    given = overrides.get(table, {}).get(key)
    return flag_name(table, key) if given is not None else f"{table}.{key}"


def as_flag(err: ConfigError, overrides: Mapping[str, Mapping[str, Any]]) -> ConfigError:
    """``err`` renamed to the flag whose value it is about (or to its TOML field)."""
    names = flag_fields(overrides)
    new = rename_field(err.field, names)
    if new == err.field:
        python = {name: field_for(name, overrides) for name in PYTHON_FIELDS}
        new = rename_field(err.field, python)
    return err if new == err.field else err.renamed(new)


@contextmanager
def flags_named(overrides: Mapping[str, Mapping[str, Any]]) -> Iterator[None]:
    """Re-raise :class:`ConfigError` under the flag the user typed (see :func:`as_flag`)."""
    try:
        yield
    except ConfigError as err:
        renamed = as_flag(err, overrides)
        if renamed is err:
            raise
        raise renamed from err


def load(args: argparse.Namespace, overrides: Mapping[str, Mapping[str, Any]]) -> Config:
    """:func:`~hcmpc.config.load_config` of ``args.config`` with errors named by flag."""
    with flags_named(overrides):
        return load_config(args.config, {k: dict(v) for k, v in overrides.items()})


def _reason(get_backend: Any, name: str, problem: Any) -> str | None:
    """Why backend ``name`` cannot solve ``problem`` (``""``: it can; None: not installed)."""
    try:
        return str(get_backend(name).supports(problem) or "")
    except Exception:  # noqa: BLE001 - an unavailable backend is reported where it is built
        return None


def check_backends(cfg: Config, overrides: Mapping[str, Mapping[str, Any]],
                   aux: bool = False) -> None:
    """Refuse a backend that cannot solve this problem (or its auxiliary problems) up front.

    The error names ``--backend``/``--aux-backend`` when the name came from the
    command line, ``solver.backend``/``solver.aux_backend`` otherwise, and says
    which backends can.
    """
    from hcmpc.solvers import backend_names, get_backend

    checks: list[tuple[str, str | None, Any]] = [("backend", cfg.solver.backend, cfg.ocp)]
    if aux and cfg.problem is not None:
        checks.append(("aux_backend", cfg.solver.aux_backend or cfg.solver.backend,
                       cfg.problem.uc(1)))
    for key, name, problem in checks:
        if name is None:
            continue
        reason = _reason(get_backend, name, problem)
        if not reason:
            continue
        able = [other for other in backend_names() if _reason(get_backend, other, problem) == ""]
        given = overrides.get("solver", {}).get(key) is not None
        if key == "aux_backend" and not given and cfg.solver.aux_backend is None:
            key = "backend"
            given = overrides.get("solver", {}).get("backend") is not None
        field = flag_name("solver", key) if given else f"solver.{key}"
        what = "the auxiliary problems of certificates" if key == "aux_backend" else "this problem"
        raise ConfigError(field, f"backend {name!r} cannot solve {what}: {reason.rstrip('.')}; "
                                 f"backends that can: {', '.join(able) or 'none installed'}")


@contextmanager
def execution_of(args: argparse.Namespace, command: str) -> Iterator[Any]:
    """The :class:`~hcmpc.settings.execution.ExecutionOptions` of ``command``'s flags.

    Inside the block an error about an execution setting (or ``split``, which
    sizes the work units) names the flag the user typed, else its TOML key.
    """
    from hcmpc.settings.execution import ExecutionOptions

    given = keywords(args, command, ExecutionOptions)
    run_flags = {f.name: f.flag for f in ExecutionOptions.declared() if f.name in given}
    run_flags["split"] = flag_name("certify", "split") \
        if getattr(args, "split", None) is not None else "certify.split"
    with fields_as(run_flags):
        yield ExecutionOptions.given(**given)
