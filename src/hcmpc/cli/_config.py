"""``hcmpc config``: the resolved run of a configuration, every setting and where it came from.

Each declared setting (:mod:`hcmpc.settings`) is listed with the value in force
and its source: ``default`` (the declaration's), ``file`` (a key of the TOML
file), ``model`` (a built-in or user model supplied it) or the flag that set it.
``--json`` prints the same as data.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from hcmpc.cli._fieldflags import RUN, add_flags, flag_names, keywords
from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli._flags import load
from hcmpc.cli._help import add_command
from hcmpc.cli._output import dumps, finalize
from hcmpc.config._fields import Table, fields_as
from hcmpc.config._target import tracking_settings
from hcmpc.fields import show
from hcmpc.settings import PROBLEM, ExecutionOptions
from hcmpc.tracking import coordinates_of

COMMAND = "config"


def add_config_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``hcmpc config`` on the subparsers object ``sub`` (main adds the trust flags)."""
    p = add_command(
        sub, COMMAND, summary="print the resolved settings of a run and where each came from",
        description="Load CONFIG with the flags given, as simulate, certify and sweep would, and "
                    "print every setting: the value in force and whether it is the default, "
                    "the file's, the model's or a flag's. Nothing is solved.",
        examples=["hcmpc config examples/mass_spring_damper.toml --steps 37",
                  "hcmpc config scalar --N 7 --sigma auto --json"])
    p.add_argument("config", help="a TOML file or the name of a built-in config")
    add_flags(p, COMMAND)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_config)
    return p


def resolved(cfg: Any) -> dict[str, dict[str, dict[str, Any]]]:
    """``{table: {key: {"value": ..., "source": ...}}}`` of every TOML setting of a run.

    The source is the run's own record (:attr:`hcmpc.runspec.RunSpec.sources`), an
    override named by its flag (the CLI fills the overrides from its flags), and a
    default the model replaced (a built-in's ``x0``) called ``model``.
    """
    flags = flag_names()
    out: dict[str, dict[str, dict[str, Any]]] = {}
    tracking = tracking_settings(Table(cfg.run.config_data or {}, ""))  # [target], [cost] S
    coords = coordinates_of(cfg.problem)
    for cls in (*RUN, *PROBLEM):
        rows: dict[str, dict[str, Any]] = {}
        settings = getattr(cfg.run, cls.TABLE) if cls in RUN else tracking[PROBLEM.index(cls)]
        for field in cls.declared():
            if not field.spec.toml:
                continue
            value = getattr(settings, field.name)
            if field.key == "simulation.x0" and value is not None and coords is not None:
                value = coords.states_out(value)  # as written: the true state
            source = cfg.run.sources.get(field.key, "default")
            if source == "override":
                source = f"flag {flags[field.key]}"
            elif source == "default" and _differs(value, field.default):
                source = "model"
            rows[field.name] = {"value": value, "source": source}
        out[cls.TABLE] = rows
    return out


def _differs(value: Any, default: Any) -> bool:
    """Whether a value is not its declared default (an array state never has one)."""
    return isinstance(value, np.ndarray) or value != default


def execution_rows(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """The ``[execution]`` settings of the flags given (they are no TOML keys)."""
    given = keywords(args, COMMAND, ExecutionOptions)
    with fields_as({f.name: f.flag for f in ExecutionOptions.declared() if f.flag}):
        options = ExecutionOptions.given(**given)
    return {f.name: {"value": getattr(options, f.name),
                     "source": f"flag {f.flag}" if f.name in given else "default"}
            for f in ExecutionOptions.declared()}


def cmd_config(args: argparse.Namespace) -> int:
    execution = execution_rows(args)
    cfg = load(args, flag_overrides(args, COMMAND))
    table = {**resolved(cfg), ExecutionOptions.TABLE: execution}
    if args.json:
        print(dumps(finalize({"command": COMMAND, "config": cfg.source, "settings": table})))
        return 0
    print(f"config  {cfg.source}")
    unset = {(cls.TABLE, f.name): f.spec.unset for cls in (*RUN, *PROBLEM, ExecutionOptions)
             for f in cls.declared()}
    for name, rows in table.items():
        print(f"[{name}]")
        for key, row in rows.items():
            value = row["value"]
            note = f": {unset[name, key]}" if value is None else ""
            if hasattr(value, "tolist"):
                value = value.tolist()
            text = show(value, "not set", toml=True)
            print(f"  {key} = {text}".ljust(44) + f"# {row['source']}{note}")
    return 0
