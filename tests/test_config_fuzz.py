"""Hypothesis fuzzing of configuration dictionaries (issue 4).

Whatever the types, shapes and values, :func:`hcmpc.config.parse_config`
either returns a :class:`~hcmpc.config.Config` or raises a subclass of
:class:`~hcmpc.exceptions.HCMPCError`; nothing else escapes.

The generic strategies' strings never contain ``":"``; code references are
fuzzed on purpose by :func:`test_code_references` (issue 10): hostile
references (the standard library, installed packages) must never be imported,
and a module beside the config that misbehaves (raises, exits, returns the
wrong thing) must still end in an ``HCMPCError``. The on-disk caches are
fuzzed too: whatever state the JSON cache and the compiled-kernel cache are
in, a load returns a verified entry or nothing, a store succeeds or raises
``CacheUnavailable``, and a compiled library is either verified and works or
is not used.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import sys
import tempfile
import tomllib
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcmpc import cache
from hcmpc.config import TOP_LEVEL_KEYS, Config, parse_config
from hcmpc.config._imports import ALIAS_PREFIX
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


# -- code references (issue 10) -----------------------------------------------------------------
FUZZ_MODULE = """
calls = []
def ok_f(x, u):
    return x + u
def ok_l(x, u):
    return x[0] ** 2 + u[0] ** 2
def boom(*args, **kwargs):
    raise RuntimeError("boom")
def leave(*args, **kwargs):
    raise SystemExit(1)
def generator_exit(*args, **kwargs):
    raise GeneratorExit
def wrong(*args, **kwargs):
    return 3
value = 3
"""
CODE_DIR = Path(tempfile.mkdtemp(prefix="hcmpc-fuzz-code-"))
(CODE_DIR / "fuzzmod.py").write_text(FUZZ_MODULE)
REFERENCES = st.sampled_from([
    "os:system", "subprocess:run", "builtins:eval", "builtins:exec", "importlib:import_module",
    "shutil:rmtree", "ctypes:CDLL", "pickle:loads", "hcmpc.reproduce:run", "numpy:save",
    "casadi:external", "os.path:join", "sys:exit",
    "fuzzmod:ok_f", "fuzzmod:ok_l", "fuzzmod:boom", "fuzzmod:leave", "fuzzmod:generator_exit",
    "fuzzmod:wrong", "fuzzmod:value", "fuzzmod:missing", "nosuch:f", "fuzzmod.sub:f",
    ":", "a:", ":b", "a:b:c", "1a:b", "a..b:c", "os:system\n", " os:system", "../os:system",
])
CODE_FIELDS = [("model", "kind"), ("model", "f"), ("cost", "l"), ("sets", "X1", "g"),
               ("sets", "X1", "h"), ("sets", "X2", "g")]


def _put(data: dict, where: tuple, value: Any) -> None:
    table = data
    for key in where[:-1]:
        if not isinstance(table.get(key), dict):
            table[key] = {}
        table = table[key]
    table[where[-1]] = value


@st.composite
def with_references(draw: st.DrawFn) -> dict:
    data = copy.deepcopy(draw(st.sampled_from([SCALAR, DOUBLE_INTEGRATOR])))
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        where = draw(st.sampled_from(CODE_FIELDS))
        _put(data, where, draw(REFERENCES))
        if where[-1] == "f" and draw(st.booleans()):
            data["model"].update(kind=draw(st.sampled_from(["nonlinear", "continuous"])), nx=1,
                                 nu=1, dt=0.1)
        if where[0] == "sets" and draw(st.booleans()):
            _put(data, (*where[:-1], "kind"), "nonlinear" if where[-1] == "g" else "cbf")
    return data


HOSTILE_MODULES = ("subprocess", "shutil", "ctypes", "pickle", "hcmpc.reproduce")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(with_references())
def test_code_references(data: dict) -> None:
    before = set(sys.modules)
    called: list[Any] = []
    real_system = os.system
    os.system = lambda *a, **k: called.append(a) or 0  # type: ignore[assignment]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                result = parse_config(data, base_dir=CODE_DIR)
            except HCMPCError:
                result = None
    finally:
        os.system = real_system
    assert result is None or isinstance(result, Config)
    assert not called
    new = {m for m in set(sys.modules) - before if not m.startswith(ALIAS_PREFIX)}
    assert not {m for m in new if m.split(".")[0] in HOSTILE_MODULES or m in HOSTILE_MODULES}, new


# -- cache states (issue 10) --------------------------------------------------------------------
ROOT_STATES = st.sampled_from(["missing", "private", "open", "file", "symlink"])
ENTRY_DAMAGE = st.sampled_from(["none", "truncate", "garbage", "flip", "chmod", "no-record",
                                "bad-record", "other-sha", "symlink", "directory"])


def _cache_root(state: str, base: Path) -> Path:
    root = base / "cache"
    if state == "private":
        root.mkdir(mode=0o700)
    elif state == "open":
        root.mkdir()
        os.chmod(root, 0o777)
    elif state == "file":
        root.write_text("x")
    elif state == "symlink":
        (base / "elsewhere").mkdir(mode=0o700)
        root.symlink_to(base / "elsewhere")
    return root


def _damage(path: Path, record: Path | None, how: str, draw: st.DrawFn) -> None:
    if not path.exists():
        return
    size = path.stat().st_size
    if how == "truncate":
        os.truncate(path, draw(st.integers(min_value=0, max_value=max(size - 1, 0))))
    elif how == "garbage":
        path.write_bytes(draw(st.binary(min_size=0, max_size=64)))
    elif how == "flip" and size:
        data = bytearray(path.read_bytes())
        i = draw(st.integers(min_value=0, max_value=size - 1))
        data[i] ^= 0x55
        path.write_bytes(bytes(data))
    elif how == "chmod":
        os.chmod(path, draw(st.sampled_from([0o644, 0o620, 0o602, 0o666, 0o777])))
    elif how == "no-record" and record is not None:
        record.unlink()
    elif how == "bad-record" and record is not None:
        record.write_text(draw(st.sampled_from(["", "{", "[]", '{"size": "x"}'])))
    elif how == "other-sha" and record is not None:
        text = json.loads(record.read_text())
        text["sha256"] = "0" * 64
        record.write_text(json.dumps(text))
    elif how == "symlink":
        path.unlink()
        path.symlink_to("/dev/null")
    elif how == "directory":
        path.unlink()
        path.mkdir()


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(root_state=ROOT_STATES, damage=ENTRY_DAMAGE, payload=st.dictionaries(
    st.text(max_size=4), st.one_of(st.integers(), st.text(max_size=4)), max_size=3),
    data=st.data())
def test_json_cache_states(root_state: str, damage: str, payload: dict, data: st.DataObject,
                           monkeypatch: Any) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = _cache_root(root_state, Path(tmp))
        monkeypatch.setenv("HCMPC_CACHE_DIR", str(root))
        try:
            path = cache.store_json("fuzz", "k1", payload)
        except cache.CacheUnavailable:
            assert root_state in ("open", "file", "symlink")
            return
        assert root_state in ("missing", "private")
        assert cache.load_json("fuzz", "k1") == payload
        _damage(path, None, damage, data.draw)
        try:
            got = cache.load_json("fuzz", "k1")
        except cache.CacheUnavailable:
            return
        assert got is None or got == payload
        if damage in ("truncate", "garbage", "flip", "symlink", "directory") and got is not None:
            assert path.is_file() and not path.is_symlink()


GCC_FOUND = shutil.which("gcc") is not None


@pytest.mark.skipif(not GCC_FOUND, reason="no C compiler")
@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(root_state=ROOT_STATES, damage=ENTRY_DAMAGE, data=st.data())
def test_kernel_cache_states(root_state: str, damage: str, data: st.DataObject,
                             monkeypatch: Any) -> None:
    import casadi as ca

    from hcmpc.solvers import codegen

    x = ca.SX.sym("x")
    source = codegen.generate_source([ca.Function("hc_fuzz", [x], [2 * x + 1])], "hcmpc_fuzz")
    with tempfile.TemporaryDirectory() as tmp:
        root = _cache_root(root_state, Path(tmp))
        monkeypatch.setenv("HCMPC_CACHE_DIR", str(root))
        first = codegen.compile_library(source, "hcmpc_fuzz", ("-O0",))
        if first is None:
            assert root_state in ("open", "file", "symlink")
            return
        _damage(first.path, first.path.with_suffix(".json"), damage, data.draw)
        lib = codegen.compile_library(source, "hcmpc_fuzz", ("-O0",))
        assert lib is not None  # rebuilt whatever was put in its place
        if damage not in ("none", "chmod"):  # content, record or file type changed
            assert not lib.cache_hit
        assert lib.function("hc_fuzz")(2.0) == 5.0  # verified before loading
