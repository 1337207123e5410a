"""Soft sets as data: ``[sets.X1] soft``/``penalty``, the ``SoftSet`` keyword, the schedule.

The keys are :class:`hcmpc.sets.soft.SoftSet`'s fields (declared once); a TOML table and the
Python keyword give the same problem, bad values are refused naming the TOML field, and the
configuration reference lists the keys for every set kind.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hcmpc import HCMPCProblem, SoftSet
from hcmpc.config import parse_config
from hcmpc.config.reference import render_markdown
from hcmpc.config.schema import SET_KINDS
from hcmpc.exceptions import ConfigError
from hcmpc.sets.soft import DEFAULT_PENALTY, HARD

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"


def msd(**sets: dict[str, Any]) -> dict[str, Any]:
    """The mass-spring-damper config with keys merged into its ``[sets.NAME]`` tables."""
    data = tomllib.loads(MSD.read_text())
    for name, keys in sets.items():
        data["sets"][name] = {**data["sets"].get(name, {}), **keys}
    return data


def test_the_keys_are_the_fields_and_the_default_is_hard() -> None:
    assert SoftSet.toml_keys() == ("soft", "penalty")
    assert SoftSet() == HARD and HARD.weight is None
    assert SoftSet(soft=True).weight == DEFAULT_PENALTY
    problem = parse_config(msd()).run.problem
    assert problem.soft_X1 == HARD and problem.soft_X2 == HARD and not problem.is_soft


@pytest.mark.parametrize("name", ["X1", "X2"])
@pytest.mark.parametrize("penalty", [None, 123.5])
def test_toml_keys_and_keyword_give_the_same_problem(name: str, penalty: float | None) -> None:
    keys: dict[str, Any] = {"soft": True, **({} if penalty is None else {"penalty": penalty})}
    problem = parse_config(msd(**{name: keys})).run.problem
    soft = getattr(problem, f"soft_{name}")
    assert soft == SoftSet(**keys)
    assert soft.penalty == (DEFAULT_PENALTY if penalty is None else penalty)
    other = "X2" if name == "X1" else "X1"
    assert getattr(problem, f"soft_{other}") == HARD
    by_keyword = HCMPCProblem(problem.dynamics, problem.cost, problem.inputs, problem.X1,
                              problem.X2, problem.N, problem.Ntilde,
                              **{f"soft_{name}": SoftSet(**keys)})
    ocp, ocp_kw = problem.hc(), by_keyword.hc()
    assert ocp.schedule.penalties() == ocp_kw.schedule.penalties()
    index = 0 if name == "X1" else -1
    assert ocp.schedule.penalties()[index] == soft.penalty
    assert ocp.is_soft and ocp.hardened().schedule.penalties() == [None] * ocp.N
    # the family softens its auxiliary problems alike: eq:VN reads X2, the tail X1 and X2
    assert problem.uc(3).is_soft == (name == "X2") and problem.tail().is_soft
    assert problem.with_horizons(8, 3).hc().is_soft


def test_a_reference_is_as_soft_as_the_set_it_names() -> None:
    data = msd()
    data["sets"]["box"] = {**data["sets"].pop("X2"), "soft": True, "penalty": 50.0}
    data["sets"]["X2"] = "box"
    problem = parse_config(data).run.problem
    assert problem.soft_X2 == SoftSet(soft=True, penalty=50.0) and problem.soft_X1 == HARD


def test_a_schedule_segment_naming_a_soft_set_is_soft() -> None:
    data = msd(X2={"soft": True, "penalty": 7.0})
    del data["horizon"]
    data["schedule"] = [{"set": "X1", "length": 3}, {"set": "X2", "length": 4}]
    cfg = parse_config(data)
    assert cfg.ocp.schedule.penalties() == [None] * 3 + [7.0] * 4


@pytest.mark.parametrize("key, value, field", [
    ("penalty", 0.0, "sets.X1.penalty"),
    ("penalty", -1.0, "sets.X1.penalty"),
    ("penalty", "large", "sets.X1.penalty"),
    ("penalty", float("inf"), "sets.X1.penalty"),
    ("penalty", float("nan"), "sets.X1.penalty"),
    ("soft", "yes", "sets.X1.soft"),
    ("soft", 1, "sets.X1.soft"),
])
def test_bad_values_name_the_field(key: str, value: Any, field: str) -> None:
    keys = {"soft": True, key: value}
    with pytest.raises(ConfigError) as err:
        parse_config(msd(X1=keys))
    assert err.value.field == field


def test_a_penalty_without_soft_is_refused() -> None:
    with pytest.raises(ConfigError, match="only a soft set has a penalty") as err:
        parse_config(msd(X2={"penalty": 10.0}))
    assert err.value.field == "sets.X2.penalty"


def test_soft_belongs_to_a_whole_set_not_to_a_part() -> None:
    data = msd()
    box = data["sets"].pop("X2")
    data["sets"]["X2"] = {"parts": [{**box, "soft": True}]}
    with pytest.raises(ConfigError, match="whole set") as err:
        parse_config(data)
    assert err.value.field == "sets.X2.parts[0].soft"


def test_the_keyword_refuses_what_is_not_a_soft_set() -> None:
    problem = parse_config(msd()).run.problem
    with pytest.raises(ConfigError) as err:
        HCMPCProblem(problem.dynamics, problem.cost, problem.inputs, problem.X1, problem.X2,
                     problem.N, problem.Ntilde, soft_X1=True)  # type: ignore[arg-type]
    assert err.value.field == "soft_X1"
    with pytest.raises(ConfigError) as err:
        SoftSet(soft=True, penalty=0.0)
    assert err.value.field == "penalty"


def test_every_set_kind_takes_the_keys_and_the_reference_lists_them() -> None:
    for kind, keys in SET_KINDS.items():
        assert ("soft" in keys and "penalty" in keys) == (kind != "domain"), kind
    text = render_markdown()
    assert text.count("| `soft` |") == len(SET_KINDS) - 1
    assert text.count("| `penalty` |") == len(SET_KINDS) - 1
    assert "1e4" in text or "10000.0" in text


def test_soft_problem_value_at_a_feasible_state_equals_the_hard_one() -> None:
    from hcmpc import HCMPC

    hard = parse_config(msd()).run.problem
    soft = parse_config(msd(X1={"soft": True}, X2={"soft": True})).run.problem
    x = np.array([0.9, -0.5])
    assert HCMPC(soft).solve(x).value == pytest.approx(HCMPC(hard).solve(x).value, rel=1e-10)
