"""Command-line flags computed from the field declarations (:mod:`hcmpc.fields`).

Every setting a command takes is declared once, in :mod:`hcmpc.settings`, with
the commands that take its flag. :func:`add_flags` registers those flags on a
command's parser (name, type, choices, metavar, and a help that ends with the
declared default), and :func:`overrides` reads the parsed values back: the TOML
tables of config overrides for fields that are TOML keys (``--steps 37`` becomes
``{"simulation": {"steps": 37}}`` and is validated, and named ``--steps`` in
errors, like the file's own value), the Python keywords for the others
(``--workers``). A flag shared by two commands is one declaration, so it has one
name, default and help everywhere.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping
from typing import Any

from hcmpc.exceptions import ConfigError
from hcmpc.fields import Declared, Settings
from hcmpc.settings import ALL, RUN


def parse_floats(flag: str, text: str) -> list[float]:
    """``"a,b,c"`` -> floats (the settings then check sizes and bounds)."""
    values = []
    for i, part in enumerate(text.split(",")):
        try:
            values.append(float(part))
        except ValueError as err:
            raise ConfigError(
                f"{flag}[{i}]", f"expected a comma-separated list of numbers, got {part.strip()!r} "
                f"in {text!r}",
            ) from err
    return values


def flagged(command: str, classes: Iterable[type[Settings]] = ALL) -> list[Declared]:
    """The declared fields whose flag ``command`` takes, in declaration order."""
    return [f for cls in classes for f in cls.declared()
            if command in f.spec.commands and f.flag is not None]


def help_text(field: Declared) -> str:
    """The flag's help: the declared sentence and where its default comes from."""
    if field.default is None and not field.spec.nullable:
        return f"{field.spec.help} (required: no default)"
    shown = field.spec.unset if field.spec.negate else field.shown_default()
    if field.spec.toml:
        return f"{field.spec.help} (default: the config's [{field.table}] {field.name}, else " \
               f"{shown})"
    return f"{field.spec.help} (default: {shown})"


def _kwargs(field: Declared) -> dict[str, Any]:
    spec = field.spec
    kwargs: dict[str, Any] = {"dest": field.dest, "help": help_text(field)}
    if spec.kind == "bool" and spec.nullable:  # three states: --NAME, --no-NAME, neither
        return {**kwargs, "action": argparse.BooleanOptionalAction, "default": None}
    if spec.kind == "bool":
        return {**kwargs, "action": "store_true"}
    kwargs["default"] = None
    if spec.kind == "str" and spec.choices:
        kwargs["choices"] = spec.choices
    elif spec.kind in ("int", "float"):
        kwargs["type"] = int if spec.kind == "int" else float
    if spec.metavar is not None and "choices" not in kwargs:
        kwargs["metavar"] = spec.metavar
    return kwargs


def add_flags(parser: argparse.ArgumentParser, command: str,
              classes: Iterable[type[Settings]] = ALL, skip: Iterable[str] = ()) -> None:
    """Register on ``parser`` the flag of every field ``command`` takes (but those in ``skip``)."""
    skipped = set(skip)
    for field in flagged(command, classes):
        if field.name not in skipped and field.key not in skipped:
            parser.add_argument(field.flag, **_kwargs(field))  # type: ignore[arg-type]


def value_of(field: Declared, args: argparse.Namespace) -> Any:
    """The value the command line gave ``field`` (``None``: not given)."""
    raw = getattr(args, field.dest, None)
    if field.spec.kind == "bool" and field.spec.nullable:
        return raw
    if field.spec.kind == "bool":
        return (not field.spec.negate) if raw else None
    if raw is None:
        return None
    if field.spec.kind == "floats" and not (field.spec.choices and raw in field.spec.choices):
        return parse_floats(field.flag or field.name, raw)
    return raw


def overrides(args: argparse.Namespace, command: str,
              classes: Iterable[type[Settings]] = ALL) -> dict[str, dict[str, Any]]:
    """``{table: {key: value}}`` of the TOML fields ``command`` takes (``None``: not given)."""
    out: dict[str, dict[str, Any]] = {}
    for field in flagged(command, classes):
        if field.spec.toml and hasattr(args, field.dest):
            out.setdefault(field.table, {})[field.name] = value_of(field, args)
    return out


def keywords(args: argparse.Namespace, command: str, cls: type[Settings]) -> dict[str, Any]:
    """The Python keywords of the fields of ``cls`` given on the command line."""
    out = {}
    for field in flagged(command, (cls,)):
        value = value_of(field, args) if hasattr(args, field.dest) else None
        if value is not None:
            out[field.name] = value
    return out


def flag_names(classes: Iterable[type[Settings]] = ALL) -> Mapping[str, str]:
    """Dotted TOML field or Python field -> flag, for every field that has one."""
    out: dict[str, str] = {}
    for cls in classes:
        for field in cls.declared():
            if field.flag is not None:
                out[field.key if field.spec.toml else field.name] = field.flag
    return out
