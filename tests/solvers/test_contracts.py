"""One meta-test over every registered backend: its contract, declared once as data.

Each backend states its required modules, its status map and its options
(kind, default); every backend must reject an unknown option and a
wrong-typed value of each of its options with the same kind of error, naming
the option, before anything is built (:meth:`Backend.validate`), and
``build_solver`` must raise the same error. Nothing here compiles or solves.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect

import pytest

from hcmpc.exceptions import ConfigError
from hcmpc.solution import Status
from hcmpc.solvers import backend_names, build_solver, get_backend
from hcmpc.solvers.base import validate_solver
from hcmpc.solvers.options import KINDS, trusting_solver_options

#: a value of the wrong type for each option kind
WRONG = {"float": "1e-3", "int": 2.5, "bool": 1, "str": 3, "flags": "-O2", "dict": [1],
         "number-or-str": [1.0]}


@pytest.fixture(scope="module")
def problems():
    from hcmpc.examples import quadrotor, scalar

    return {"lq": scalar.problem(5, 3).hc(), "nlp": quadrotor.problem(4, 2).hc()}


def _problem(backend, problems):
    return problems["lq"] if backend.supports(problems["nlp"]) else problems["nlp"]


@pytest.mark.parametrize("name", backend_names())
def test_contract_is_declared(name: str) -> None:
    backend = get_backend(name)
    assert backend.name == name
    assert backend.install_hint
    assert backend.requires and all(importlib.util.find_spec(m) for m in backend.requires)
    assert backend.status_map and all(isinstance(v, Status) for v in backend.status_map.values())
    assert Status.OPTIMAL in backend.status_map.values()
    for opt_name, option in backend.options.items():
        assert option.kind in KINDS, (name, opt_name)
        assert option.doc, (name, opt_name)
        if option.choices and option.default is not None:
            assert option.default in option.choices


@pytest.mark.parametrize("name", backend_names())
def test_declared_defaults_are_the_solvers_defaults(name: str) -> None:
    """Where the solver class takes an option as a keyword, its default is the declared one."""
    backend = get_backend(name)
    built = type(backend).build
    solver_cls = inspect.signature(built).return_annotation
    cls = getattr(importlib.import_module(type(backend).__module__), str(solver_cls), None)
    if cls is None:
        pytest.skip(f"{name}: solver class not resolvable from {solver_cls!r}")
    params = inspect.signature(cls.__init__).parameters
    for opt_name, option in backend.options.items():
        if option.default is not None and opt_name in params:
            assert params[opt_name].default == option.default, (name, opt_name)


@pytest.mark.parametrize("name", backend_names())
def test_unknown_option_is_rejected_the_same_way(name: str, problems) -> None:
    backend = get_backend(name)
    problem = _problem(backend, problems)
    with pytest.raises(ConfigError, match="solver.options") as err:
        backend.validate(problem, {"no_such_option_xyz": 1.0})
    assert "no_such_option_xyz" in str(err.value)
    with pytest.raises(ConfigError, match="no_such_option_xyz"):
        validate_solver(problem, name, no_such_option_xyz=1.0)


@pytest.mark.parametrize("name", backend_names())
def test_wrong_type_of_every_option_is_rejected(name: str, problems) -> None:
    backend = get_backend(name)
    problem = _problem(backend, problems)
    for opt_name, option in backend.options.items():
        with pytest.raises(ConfigError, match=f"solver.options.{opt_name}"):
            backend.validate(problem, {opt_name: WRONG[option.kind]})


@pytest.mark.parametrize("name", ["daqp", "daqp-fast", "osqp", "ipopt"])
def test_build_raises_what_validate_raises(name: str, problems) -> None:
    problem = problems["lq"]
    for options in ({"no_such_option_xyz": 1}, {next(iter(get_backend(name).options)): [1]}):
        with pytest.raises(ConfigError) as from_validate:
            validate_solver(problem, name, **options)
        with pytest.raises(ConfigError) as from_build:
            build_solver(problem, name, **options)
        assert from_validate.value.field == from_build.value.field


def test_unknown_codes_are_solver_errors() -> None:
    for name in backend_names():
        table = get_backend(name).status_map
        assert Status.from_code(dict(table), "no such code") is Status.SOLVER_ERROR


def _solver_class(backend):
    solver_cls = inspect.signature(type(backend).build).return_annotation
    return getattr(importlib.import_module(type(backend).__module__), str(solver_cls), None)


@pytest.mark.parametrize("name", backend_names())
def test_capabilities_are_declared_once_and_hold(name: str, problems) -> None:
    """What the registry declares is what the backend and its solvers do."""
    import tomllib
    from pathlib import Path

    from hcmpc.solvers import Capabilities, capabilities

    caps = capabilities(name)
    backend = get_backend(name)
    assert isinstance(caps, Capabilities) and backend.capabilities == caps
    assert backend.install_hint == caps.install_hint and caps.install_hint
    assert backend.approximate is (not caps.converged)
    assert bool(backend.supports(problems["nlp"])) is caps.linear_only
    assert backend.supports(problems["lq"]) == ""
    # compiler flags are an option of compiling backends only; export-c compiles the exported
    # library with the flags its verification used, so it takes none
    assert ("flags" in backend.options) is (caps.compiles and name != "export-c")
    cls = _solver_class(backend)
    assert cls is not None and cls.backend_name == name
    assert cls.is_approximate is (not caps.converged)
    assert cls.uses_initial_guess is caps.initial_guess
    if caps.extra is not None:
        pyproject = tomllib.loads((Path(__file__).parents[2] / "pyproject.toml").read_text())
        assert caps.extra in pyproject["project"]["optional-dependencies"]
        assert f"hcmpc[{caps.extra}]" in caps.install_hint


def test_every_backend_list_is_computed_from_the_declarations() -> None:
    from hcmpc.bench import hcmpc_backends
    from hcmpc.certificates.report import assumptions
    from hcmpc.solvers import backends_with, capabilities
    from hcmpc.backends import converged_nlp_backends, fallback_backends
    from hcmpc.solvers.rti import RTI_OPTIONS
    from hcmpc.solvers.sqp import OPTIONS as SQP_OPTIONS

    assert sorted(hcmpc_backends()) == backend_names() and "sqp" in hcmpc_backends()
    nlp = converged_nlp_backends()
    assert set(nlp) == {n for n in backend_names()
                        if capabilities(n).converged and not capabilities(n).linear_only}
    assert "rti" not in nlp and "sqp" in nlp and "daqp" not in nlp
    assert RTI_OPTIONS["init_backend"].choices == SQP_OPTIONS["init_backend"].choices == \
        fallback_backends()
    assert backends_with(converged=False) == ["rti"]
    with pytest.raises(ConfigError, match="not a backend capability"):
        backends_with(fast=True)
    from hcmpc.controller import HCMPC
    from hcmpc.examples import scalar

    with pytest.raises(ConfigError, match="returns approximate iterates") as err:
        assumptions.refuse_approximate(HCMPC(scalar.problem(5, 3), backend="rti"))
    assert f"({', '.join(backends_with(converged=True, linear_only=True))} for QPs; " \
           f"{', '.join(nlp)} for NLPs)" in str(err.value)


def test_the_cache_key_is_one_public_function(problems) -> None:
    from hcmpc.controller import HCMPC, solver_key
    from hcmpc.examples import scalar

    mpc = HCMPC(scalar.problem(5, 3))
    mpc.solver  # noqa: B018 - builds the main solver
    mpc.uc(2)
    assert solver_key("daqp", "hc", 5, 3) in mpc.cache
    assert mpc.cache.peek(solver_key("daqp", "uc", 2)) is mpc.uc(2)
@pytest.mark.parametrize("name", backend_names())
def test_options_that_are_not_data_are_refused(name: str, problems) -> None:
    """Pass-through names outside the declared table and unsafe values need an allowance."""
    backend = get_backend(name)
    given = {}
    if backend.passthrough:
        given[f"{backend.passthrough}.output_file"] = "/tmp/hcmpc-never-written.txt"
    if "flags" in backend.options:
        given["flags"] = ["-fplugin=/tmp/evil.so"]
    if not given:
        pytest.skip(f"{name}: every declared option is data")
    for key, value in given.items():
        with pytest.raises(ConfigError, match=rf"solver\.options\.{key}: refused"):
            backend.checked_options({key: value})
        with trusting_solver_options([key]):
            assert backend.checked_options({key: value})[key] == \
                (tuple(value) if isinstance(value, list) else value)
