"""``[target] x/u`` and ``[cost] S/u_prev``: keyword, TOML key and flag read back the same.

The generic meta-test (test_roundtrip.py) checks every field's keyword and flag parsing;
here each field goes all the way: a value written as the keyword, as the TOML key of a
config and as the flag of every command that declares it gives the same problem
(its coordinates, :mod:`hcmpc.tracking`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc.cli._fieldflags import overrides as flag_overrides
from hcmpc.cli.main import build_parser, main
from hcmpc.config import load_config, parse_config
from hcmpc.config.reference import render_markdown
from hcmpc.exceptions import ConfigError
from hcmpc.settings import InputRateSettings, TargetSettings
from hcmpc.settings.target import SetpointSwitch

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"
#: the file's own S (the u_prev flag needs one); MSD holds x_s = (0.5, 0) with u_s = 1
RATE = "R = 0.1\nS = [2.0]"
#: field -> (value, what the loaded config reads back)
CASES: dict[str, tuple[Any, Any]] = {
    "target.x": ([0.5, 0.0], lambda c: c.problem.coordinates.x_s),
    "target.u": ([1.0], lambda c: c.problem.coordinates.u_s),
    "cost.u_prev": ([0.25], lambda c: c.simulation.x0[-1:]),
    "cost.S": ([3.0], lambda c: np.diag(c.problem.coordinates.S)),
}
OWNER = {"target": TargetSettings, "cost": InputRateSettings}


def config_text(key: str, value: Any) -> str:
    table, name = key.split(".")
    text = MSD.read_text().replace("R = 0.1", RATE if key == "cost.u_prev" else "R = 0.1")
    written = f"{name} = {value!r}"
    if table == "cost":
        return text.replace("R = 0.1", f"R = 0.1\n{written}", 1).replace("S = [2.0]\nS", "S")
    extra = "x = [0.5, 0.0]\n" if key == "target.u" else ""
    return text + f"\n[target]\n{extra}{written}\n"


@pytest.mark.parametrize("key", sorted(CASES))
def test_keyword_toml_and_flag_read_back_the_same(key: str, tmp_path: Path) -> None:
    value, read = CASES[key]
    table, name = key.split(".")
    field = OWNER[table].field(name)
    assert np.array_equal(getattr(OWNER[table](**{name: value}), name), value)
    path = tmp_path / "c.toml"
    path.write_text(config_text(key, value))
    from_file = load_config(path)
    assert np.allclose(read(from_file), value)
    for command in field.spec.commands:
        base = MSD
        if key != "target.x":  # the flag needs the rest of its table in the file
            base = tmp_path / "base.toml"
            base.write_text(config_text(key, value).replace(f"{name} = {value!r}\n", "", 1))
        args = build_parser().parse_args([command, str(base), field.flag,
                                          ",".join(map(str, value))])
        given = flag_overrides(args, command)
        assert given[table][name] == value
        assert np.allclose(read(load_config(base, given)), value), command


def test_no_flag_for_the_rate_weight_and_every_field_in_the_reference() -> None:
    assert InputRateSettings.field("S").flag is None
    page = render_markdown()
    for cls in (TargetSettings, SetpointSwitch):
        for field in cls.declared():
            flag = f"`{field.flag}`" if field.flag else "—"
            assert f"| `{field.name}` | {flag} |" in page, field.key
    for field in InputRateSettings.declared():
        assert f"| `{field.name}` |" in page, field.key


@pytest.mark.parametrize(("argv", "flag"), [
    (["simulate", str(MSD), "--target", "0.5,x"], "--target[1]"),
    (["simulate", str(MSD), "--target", "0.5"], "--target"),
    (["certify", str(MSD), "--target", "1.5,0"], "--target"),
    (["simulate", str(MSD), "--target", "0.5,0", "--target-u", "3"], "--target-u"),
])
def test_bad_flags_are_refused_naming_the_flag(argv: list[str], flag: str, capsys: Any) -> None:
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith(f"hcmpc: error: {flag}")


def test_keywords_refuse_bad_values_naming_the_field() -> None:
    with pytest.raises(ConfigError) as err:
        InputRateSettings(S=(-1.0,))
    assert err.value.field == "S[0]"
    with pytest.raises(ConfigError) as err:
        parse_config({**tomllib.loads(MSD.read_text()), "target": {"x": "0.5"}})
    assert err.value.field == "target.x"
