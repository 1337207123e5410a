"""Meta-test: every declared setting reads back the same through its keyword, TOML key and flags.

The tables of :mod:`hcmpc.settings` are walked: for every field of every
settings class, a value other than the default is generated from its
declaration (:mod:`hcmpc.fields`) and read back through the Python keyword, the
TOML key (fields of a config table) and the flag of every command that declares
it; a value outside the declared bounds or choices is refused naming the field
in all three forms (``steps``, ``simulation.steps``, ``--steps``).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc.cli._fieldflags import flagged, help_text, keywords
from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli.main import build_parser, main
from hcmpc.config import load_config
from hcmpc.config.reference import render_markdown
from hcmpc.exceptions import ConfigError
from hcmpc.fields import Declared, Settings

ROOT = Path(__file__).resolve().parents[2]
SCALAR = ROOT / "examples" / "scalar.toml"
#: what a command needs on its command line besides the flag under test
COMMANDS = {"simulate": ["simulate", str(SCALAR)], "certify": ["certify", str(SCALAR)],
            "export": ["export", str(SCALAR), "--out", "unused-dir"],
            "config": ["config", str(SCALAR)],
            "sweep": ["sweep", str(SCALAR), "--N", "6", "--Ntilde", "3"],
            "invariant": ["invariant", str(SCALAR), "--within", "X2"],
            "bench": ["bench", "scalar"]}


def every_settings_class() -> list[type[Settings]]:
    """Every settings class of the package (``hcmpc.cli.main`` imports them all)."""
    found, todo = [], list(Settings.__subclasses__())
    while todo:
        cls = todo.pop(0)
        found.append(cls)
        todo += cls.__subclasses__()
    return sorted(found, key=lambda c: (c.__module__, c.__name__))


ALL = every_settings_class()
FIELDS = [f for cls in ALL for f in cls.declared()]
IDS = [f"{f.table}.{f.name}" for f in FIELDS]


def sample(field: Declared) -> Any:
    """A valid value other than the default, from the declaration."""
    spec, default = field.spec, field.default
    if field.name == "x0" or field.key in ("target.x", "target.switch.x"):
        return (1.5,)  # the scalar example has one state (x+ = 1.5 x + u: u_s = -0.75)
    if field.key in ("target.u", "target.switch.u", "cost.u_prev", "cost.S"):
        return (-0.75,) if field.key.startswith("target") else (0.5,)  # and one input
    if field.key == "target.switch":
        return ({"step": 5, "x": [1.5]},)
    if field.name == "scheduler":
        return "tcp://127.0.0.1:1"
    if field.owner.__name__ == "SweepOptions" and field.name in ("N", "Ntilde"):
        return "6:7"  # a grid spec (read back as the horizons it names)
    if spec.kind == "bool":
        return not default
    if spec.kind == "str":
        return next(c for c in reversed(spec.choices) if c != default) if spec.choices \
            else "daqp" if field.name.endswith("backend") else "text"
    if spec.kind == "floats":
        low = spec.gt if spec.gt is not None else 0.0
        high = spec.lt if spec.lt is not None else low + 1.0
        return tuple(low + (high - low) * (i + 2) / ((spec.length or 1) + 3)
                     for i in range(spec.length or 1))
    if spec.kind == "path":
        return Path("store.jsonl")
    if spec.kind == "table":
        return {}
    low = spec.ge if spec.ge is not None else spec.gt if spec.gt is not None else 0
    if spec.kind == "int":
        value = (default if default is not None else int(low)) + 3
        return min(value, int(spec.le)) if spec.le is not None else value
    high = spec.lt if spec.lt is not None else spec.le
    if high is not None:
        return (low + high) / 2 if default != (low + high) / 2 else (low + 3 * high) / 4
    return (default or max(low, 1.0)) * 2.5 + 0.25


def out_of_bounds(field: Declared) -> Any:
    """A value the declaration refuses (``None``: it accepts every value of its kind)."""
    spec = field.spec
    if spec.kind == "bool":
        return "yes"
    if spec.kind == "str" and spec.choices:
        return "no-such-choice"
    if spec.kind == "floats" and spec.gt is not None:
        return tuple([spec.gt] * (spec.length or 1))
    if spec.kind in ("int", "float"):
        if spec.ge is not None:
            return type_of(spec)(spec.ge - 1)
        if spec.gt is not None:
            return type_of(spec)(spec.gt)
        if spec.lt is not None:
            return spec.lt
    return None


def type_of(spec: Any) -> type:
    return int if spec.kind == "int" else float


def same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-15)
    return a == b


def typed(value: Any) -> str:
    """The value as typed on the command line."""
    if isinstance(value, (tuple, list)):
        return ",".join(repr(float(v)) for v in value)
    return str(value)


def toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    if isinstance(value, dict):
        return "{}"
    return repr(value)


def read_back(cfg: Any, field: Declared) -> Any:
    return getattr(getattr(cfg.run, field.table), field.name)


def test_every_field_has_a_sample_and_help() -> None:
    for field in FIELDS:
        assert field.spec.help and not field.spec.help.endswith("."), field.key
        if field.spec.kind != "table":  # [solver.options]: what it holds is the backend's
            assert not same(field.validate(sample(field)), field.default), field.key
        assert field.validate(sample(field)) is not None


def build(owner: type[Settings], **values: Any) -> Settings:
    """``owner(**values)`` with its required fields (no default) given samples."""
    required = {f.name: sample(f) for f in owner.declared()
                if f.default is None and not f.spec.nullable}
    return owner(**{**required, **values})


@pytest.mark.parametrize("field", FIELDS, ids=IDS)
def test_keyword_reads_back_and_refuses_out_of_bounds(field: Declared) -> None:
    value = sample(field)
    assert same(getattr(build(field.owner, **{field.name: value}), field.name),
                field.validate(value))
    bad = out_of_bounds(field)
    if bad is not None:
        with pytest.raises(ConfigError) as err:
            build(field.owner, **{field.name: bad})
        assert err.value.field.split("[")[0] == field.name
    if field.default is None and not field.spec.nullable:
        others = {f.name: sample(f) for f in field.owner.declared()
                  if f.default is None and not f.spec.nullable and f.name != field.name}
        with pytest.raises(ConfigError, match="a value is required") as err:
            field.owner(**others)
        assert err.value.field == field.name


#: fields of a config table (the invariant-set keys are read from a [sets.NAME] table:
#: tests/sets/test_invariant_config.py)
TOML_FIELDS = [f for f in FIELDS if f.spec.toml and f.table in ("horizon", "simulation", "solver",
                                                                  "certify")]


@pytest.mark.parametrize("field", TOML_FIELDS, ids=[f.key for f in TOML_FIELDS])
def test_toml_key_reads_back_and_refuses_out_of_bounds(field: Declared, tmp_path: Path) -> None:
    def write(value: Any) -> Path:
        data = tomllib.loads(SCALAR.read_text())
        data.get(field.table, {}).pop(field.name, None)
        text = SCALAR.read_text()
        if field.table in data and field.table in ("horizon", "simulation", "solver"):
            # the example has this table: replace the key inside it
            lines, out, inside = text.splitlines(), [], False
            for line in lines:
                if line.startswith("["):
                    inside = line.strip() == f"[{field.table}]"
                    out.append(line)
                    if inside:
                        out.append(f"{field.name} = {toml(value)}")
                    continue
                if inside and line.split("=")[0].strip() == field.name:
                    continue
                out.append(line)
            text = "\n".join(out) + "\n"
        else:
            text += f"\n[{field.table}]\n{field.name} = {toml(value)}\n"
        path = tmp_path / "c.toml"
        path.write_text(text)
        return path

    value = sample(field)
    if field.spec.kind != "table":
        assert same(read_back(load_config(write(value)), field), value)
    bad = out_of_bounds(field)
    if bad is not None:
        with pytest.raises(ConfigError) as err:
            load_config(write(bad))
        assert err.value.field.split("[")[0] == field.key


FLAG_CASES = [(f, c) for f in FIELDS for c in f.spec.commands if f.flag]


@pytest.mark.parametrize(("field", "command"), FLAG_CASES,
                         ids=[f"{c}:{f.flag}" for f, c in FLAG_CASES])
def test_flag_reads_back_the_same_in_every_command(field: Declared, command: str) -> None:
    value = sample(field)
    argv = [*COMMANDS[command], field.flag] + ([] if field.spec.kind == "bool" else [typed(value)])
    args = build_parser().parse_args(argv)
    if field in TOML_FIELDS:
        given = flag_overrides(args, command)
        assert [v for v in given[field.table].values() if v is not None]
        assert same(read_back(load_config(SCALAR, given), field), value)
        untouched = flag_overrides(build_parser().parse_args(COMMANDS[command]), command)
        assert all(v is None for t in untouched.values() for v in t.values())
    else:
        given = keywords(args, command, field.owner)
        assert same(getattr(build(field.owner, **given), field.name), field.validate(value))


BAD_FLAGS = [(f, c) for f, c in FLAG_CASES if out_of_bounds(f) is not None
             and f.spec.kind != "bool" and not (f.spec.kind == "str" and f.spec.choices)]


@pytest.mark.parametrize(("field", "command"), BAD_FLAGS,
                         ids=[f"{c}:{f.flag}" for f, c in BAD_FLAGS])
def test_out_of_bounds_flag_is_refused_naming_the_flag(field: Declared, command: str,
                                                       capsys: Any) -> None:
    argv = [*COMMANDS[command], field.flag, typed(out_of_bounds(field))]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hcmpc: error: {field.flag}"), err


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_flag_has_one_help_on_every_command(command: str) -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    helps = {a.option_strings[0]: a.help for a in sub.choices[command]._actions
             if a.option_strings}
    for field in flagged(command, ALL):
        assert helps[field.flag] == help_text(field), (command, field.flag)


def test_reference_page_names_each_toml_field_and_flag() -> None:
    page = render_markdown()
    for field in TOML_FIELDS:
        flag = f"`{field.flag}`" if field.flag else "—"
        assert f"| `{field.name}` | {flag} |" in page, field.key


def test_config_command_shows_a_flag_and_marks_defaults(capsys: Any) -> None:
    assert main(["config", str(ROOT / "examples" / "mass_spring_damper.toml"),
                 "--steps", "37"]) == 0
    lines = capsys.readouterr().out.splitlines()
    steps = next(line for line in lines if line.strip().startswith("steps = 37"))
    assert steps.endswith("# flag --steps")
    tol = next(line for line in lines if line.strip().startswith("tol = "))
    assert tol.endswith("# default")


def test_sweep_refuses_certify_steps_and_unknown_keywords() -> None:
    from hcmpc.exceptions import ConfigError
    from hcmpc.sweep import sweep

    with pytest.raises(ConfigError, match=r"^steps: a sweep's closed-loop steps are"):
        sweep(SCALAR, N="2", Ntilde="3", steps=5)
    with pytest.raises(ConfigError, match=r"^wokers: unknown certify option"):
        sweep(SCALAR, N="2", Ntilde="3", wokers=2)


def test_documented_aux_backend_default_is_what_the_controller_picks() -> None:
    """The reference, the help and ``Settings`` said "backend"; the controller picks sqp."""
    from hcmpc.compilation import find_compiler
    from hcmpc.controller import HCMPC
    from hcmpc.examples import quadrotor, scalar
    from hcmpc.backends import AUX_BACKEND_DEFAULT, AUX_NLP_BACKEND
    from hcmpc.transcription.sqp_kernels import hpipm_paths

    assert AUX_BACKEND_DEFAULT in " ".join(render_markdown().split())
    assert AUX_BACKEND_DEFAULT.startswith(f"{AUX_NLP_BACKEND} for nonlinear problems")
    nonlinear = HCMPC(quadrotor.problem(4, 2))
    able = bool(find_compiler()) and hpipm_paths() is not None
    assert nonlinear.aux_backend == (AUX_NLP_BACKEND if able else nonlinear.backend)
    assert HCMPC(scalar.problem(5, 3)).aux_backend == "daqp"  # "else the backend"


def test_every_kind_has_its_check_and_its_toml_type() -> None:
    from hcmpc import fields

    assert set(fields._CHECKS) == set(fields.KINDS)
    assert all(fields.KINDS.values())
