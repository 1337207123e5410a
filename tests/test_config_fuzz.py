"""Hypothesis fuzzing of configuration dictionaries (issue 4).

Whatever the types, shapes and values, :func:`hcmpc.config.parse_config`
either returns a :class:`~hcmpc.config.Config` or raises a subclass of
:class:`~hcmpc.exceptions.HCMPCError`; nothing else escapes.

Strings never contain ``":"`` so that no fuzzed ``kind`` names a
``"module:function"`` to import.
"""

from __future__ import annotations

import copy
import tomllib
import warnings
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcmpc.config import TOP_LEVEL_KEYS, Config, parse_config
from hcmpc.config._models import MODEL_KINDS
from hcmpc.config._sets import SET_KINDS
from hcmpc.exceptions import HCMPCError

ROOT = Path(__file__).resolve().parents[1]
SCALAR = tomllib.loads((ROOT / "examples" / "scalar.toml").read_text())
DOUBLE_INTEGRATOR = tomllib.loads((ROOT / "examples" / "double_integrator.toml").read_text())

KNOWN_KEYS = sorted({
    *TOP_LEVEL_KEYS, *MODEL_KINDS, *SET_KINDS, *(k for keys in MODEL_KINDS.values() for k in keys),
    *(k for keys in SET_KINDS.values() for k in keys), "kind", "X1", "X2", "N", "Ntilde", "x0",
    "steps", "tol", "warm_start", "backend", "options", "mode", "sigma", "delta", "lower",
    "upper", "Q", "R", "set", "length", "label", "epsilon", "threshold", "holdability_c",
})

text = st.text(alphabet=st.characters(blacklist_characters=":", blacklist_categories=("Cs",)),
               max_size=8)
keys = st.one_of(st.sampled_from(KNOWN_KEYS), text)
numbers = st.one_of(
    st.integers(min_value=-10, max_value=10),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 1e-300, 1e300, -1e300, float("nan"), float("inf")]),
)
leaves = st.one_of(numbers, st.booleans(), text, st.sampled_from(sorted(MODEL_KINDS) + sorted(SET_KINDS)),
                   st.none())
matrices = st.lists(st.lists(numbers, min_size=0, max_size=3), min_size=0, max_size=3)
values = st.recursive(
    st.one_of(leaves, matrices),
    lambda children: st.one_of(
        st.lists(children, max_size=4),
        st.dictionaries(keys, children, max_size=4),
    ),
    max_leaves=12,
)


def check(data: Any) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numerical warnings from extreme values are fine
        try:
            result = parse_config(data)
        except HCMPCError:
            return
    assert isinstance(result, Config)


def paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw: st.DrawFn, base: dict) -> dict:
    """A valid config with a few random edits: replace, delete or add entries."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        candidates = paths(data)
        path = draw(st.sampled_from(candidates))
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if not path:
            continue
        parent = data
        for step in path[:-1]:
            parent = parent[step]
        last = path[-1]
        if action == "replace":
            parent[last] = draw(values)
        elif action == "delete" and isinstance(parent, dict):
            del parent[last]
        elif action == "add" and isinstance(parent[last], dict):
            parent[last][draw(keys)] = draw(values)
        elif isinstance(parent, list) and action == "delete":
            parent.pop(last)
    return data


FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@FUZZ
@given(st.dictionaries(keys, values, max_size=6))
def test_random_dicts(data: dict) -> None:
    check(data)


@FUZZ
@given(values)
def test_random_top_level_values(data: Any) -> None:
    check(data)


@FUZZ
@given(mutated(SCALAR))
def test_mutated_scalar(data: dict) -> None:
    check(data)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated(DOUBLE_INTEGRATOR))
def test_mutated_double_integrator(data: dict) -> None:
    check(data)


@FUZZ
@given(
    st.fixed_dictionaries(
        {"model": st.fixed_dictionaries({"kind": st.just("linear"), "A": matrices, "B": matrices})},
        optional={
            "cost": st.fixed_dictionaries({}, optional={"Q": matrices, "R": matrices}),
            "inputs": st.fixed_dictionaries({}, optional={"lower": st.lists(numbers, max_size=3),
                                                          "upper": st.lists(numbers, max_size=3)}),
            "sets": st.dictionaries(st.sampled_from(["X1", "X2", "other"]),
                                    st.one_of(values, st.fixed_dictionaries(
                                        {}, optional={"kind": st.sampled_from(sorted(SET_KINDS)),
                                                      "lower": st.lists(numbers, max_size=3),
                                                      "upper": st.lists(numbers, max_size=3),
                                                      "H": matrices, "h": st.lists(numbers, max_size=3),
                                                      "gamma": numbers, "a": matrices,
                                                      "parts": st.lists(st.sampled_from(["X1", "X2", "other"]))}))),
            "horizon": st.fixed_dictionaries({}, optional={"N": numbers, "Ntilde": numbers}),
            "simulation": st.fixed_dictionaries({}, optional={"x0": st.lists(numbers, max_size=3),
                                                              "steps": numbers}),
            "certify": st.fixed_dictionaries({}, optional={"sigma": st.lists(numbers, max_size=5),
                                                           "mode": leaves}),
        },
    )
)
def test_structured_linear(data: dict) -> None:
    check(data)
