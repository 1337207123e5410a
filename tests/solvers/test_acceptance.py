"""Issue 30, item 3: the acceptance check is hcmpc's, not the solver's.

A solver tolerance at ``1e300`` once switched the solution check off: the check's
tolerances were derived from the solver's (sqp ``tol = 1e300`` on the pendulum
returned ``x_j = x_0, u = 0`` with V = 37.5 instead of 122.355, called optimal) and
the DAQP backends skipped the value check (``dual_tol = 1.0``: V off by up to 0.03 %
on the double integrator, called optimal). Now

* every tolerance option a backend declares (found from its option tables, not from
  a list here) has a bound; a looser value is refused, naming the option, whatever
  the caller allows;
* at its bound the option gives the default's values or flagged solutions;
* and the check itself no longer reads the solver's tolerances: a solver built
  around the option check (its class called directly) with tolerances at ``1e300``
  gets its solutions flagged or polished to the default's values.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hcmpc.config import load_config
from hcmpc.exceptions import ConfigError
from hcmpc.fields import INT_MAX
from hcmpc.solution import Status
from hcmpc.solvers import backend_names, build_solver, get_backend
from hcmpc.solvers.base import validate_solver
from hcmpc.solvers.options import trusting_solver_options

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def declared_tolerances() -> list[tuple[str, str, float]]:
    """``(backend, option, bound)`` of every declared tolerance option of every backend."""
    out = []
    for name in backend_names():
        backend = get_backend(name)
        tables = [("", backend.options)]
        if backend.passthrough:
            tables.append((backend.passthrough + ".", backend.passthrough_options))
        tables += [(f"{key}.", opt.table) for key, opt in backend.options.items() if opt.table]
        for prefix, table in tables:
            out += [(name, prefix + key, opt.le) for key, opt in table.items() if opt.tolerance]
    return out


def _given(backend: str, option: str, value: float) -> dict:
    """``{option: value}``, nested where ``option`` is a key of a table option (``hpipm.x``)."""
    head, _, key = option.partition(".")
    if key and get_backend(backend).options.get(head) is not None:
        return {head: {key: value}}
    return {option: value}


TOLERANCES = declared_tolerances()


@pytest.fixture(scope="module")
def problems():
    pendulum = load_config(EXAMPLES / "pendulum" / "pendulum.toml").ocp
    lq = load_config(EXAMPLES / "double_integrator.toml")
    return {"nlp": pendulum, "lq": lq.ocp, "lq_x0": np.asarray(lq.simulation.x0, dtype=float)}


def _problem(backend: str, problems):
    return problems["lq"] if get_backend(backend).supports(problems["nlp"]) else problems["nlp"]


def _states(problem, problems) -> list[np.ndarray]:
    if not problem.is_linear_quadratic:
        return [np.array([0.5, 0.0]), np.array([-0.3, 0.8])]
    return [problems["lq_x0"] * f for f in (1.0, 0.6, -0.8)]


def test_the_tolerances_come_from_the_tables() -> None:
    found = {(b, o) for b, o, _ in TOLERANCES}
    for case in [("sqp", "tol"), ("daqp", "dual_tol"), ("daqp-fast", "dual_tol"),
                 ("ipopt", "ipopt.tol"), ("ipopt", "ipopt.constr_viol_tol"), ("fatrop", "tol"),
                 ("fatrop", "fatrop.tol"), ("osqp", "eps_abs"), ("ipopt-compiled", "ipopt.tol"),
                 ("rti", "hpipm.res_g_max")]:
        assert case in found, case


@pytest.mark.parametrize("backend, option, bound", TOLERANCES)
def test_a_tolerance_at_1e300_is_refused(backend: str, option: str, bound: float,
                                         problems) -> None:
    problem = _problem(backend, problems)
    pattern = rf"^solver\.options\.{re.escape(option)}: refused: 1e\+300 is looser"
    with pytest.raises(ConfigError, match=pattern):
        validate_solver(problem, backend, **_given(backend, option, 1e300))
    with trusting_solver_options([option]), pytest.raises(ConfigError, match=pattern):
        build_solver(problem, backend, **_given(backend, option, 1e300))  # cannot be allowed


@pytest.mark.parametrize("backend, option, bound", TOLERANCES)
def test_a_tolerance_at_its_bound_gives_the_defaults_values_or_flags(
        backend: str, option: str, bound: float, problems) -> None:
    problem = _problem(backend, problems)
    default = build_solver(problem, backend)
    loose = build_solver(problem, backend, **_given(backend, option, bound))
    solved = 0
    for x0 in _states(problem, problems):
        ref = default.solve(x0, check=False)
        sol = loose.solve(x0, check=False)
        solved += ref.success
        if sol.success:
            assert ref.success, (x0, ref.message)
            assert abs(sol.value - ref.value) <= 1e-6 * max(1.0, abs(ref.value)), (x0, sol)
    assert solved


def _pendulum_solvers(problem):
    """NLP solvers built around the option check, every stopping tolerance at 1e300."""
    from hcmpc.solvers.fatrop_ import FatropSolver
    from hcmpc.solvers.ipopt_ import IpoptSolver
    from hcmpc.solvers.ipopt_compiled import IpoptCompiledSolver
    from hcmpc.solvers.sqp import SQPSolver

    ipopt = {f"ipopt.{k}": 1e300 for k in ("tol", "constr_viol_tol", "dual_inf_tol",
                                           "compl_inf_tol", "acceptable_tol")}
    yield "sqp", SQPSolver(problem, tol=1e300, qp_tol=1e300, fallback=False)
    yield "ipopt", IpoptSolver(problem, **ipopt)
    yield "ipopt-compiled", IpoptCompiledSolver(problem, **ipopt)
    yield "fatrop", FatropSolver(problem, tol=1e300)
    # tol alone: IPOPT stops feasible (constr_viol_tol 1e-10) at V off by 7e-8, which only
    # the first-order check sees
    yield "ipopt tol", IpoptSolver(problem, **{"ipopt.tol": 1e300})
    yield "ipopt-compiled tol", IpoptCompiledSolver(problem, **{"ipopt.tol": 1e300})


def test_the_check_does_not_read_the_solvers_tolerance(problems) -> None:
    """The issue's case: sqp ``tol = 1e300`` gave V = 37.5 (u = 0) instead of 122.355."""
    problem = problems["nlp"]
    x0 = np.array([0.5, 0.0])
    ref = build_solver(problem, "ipopt").solve(x0)
    for name, solver in _pendulum_solvers(problem):
        solver.checks_kkt = True  # what build_solver sets for a tolerance of the user's
        sol = solver.solve(x0, check=False)
        if sol.success:
            assert abs(sol.value - ref.value) <= 1e-9 * abs(ref.value), (name, sol.value)
        else:
            assert sol.status is Status.INACCURATE, (name, sol.status)


def test_a_tuned_tolerance_turns_the_first_order_check_on(problems) -> None:
    problem, x0 = problems["nlp"], np.array([0.5, 0.0])
    assert not build_solver(problem, "ipopt").checks_kkt  # hcmpc's tolerances: IPOPT's test
    for backend, option in [("ipopt", "tol"), ("ipopt", "ipopt.constr_viol_tol"),
                            ("fatrop", "fatrop.tol"), ("sqp", "qp_tol")]:
        solver = build_solver(problem, backend, **{option: 1e-7})
        assert solver.checks_kkt, (backend, option)
        assert solver.solve(x0).success  # a right solution passes it
    from hcmpc.solvers.ipopt_ import IpoptSolver

    loose = IpoptSolver(problem, **{"ipopt.tol": 1e300})
    assert loose.solve(x0, check=False).success  # no check of its own: accepted at 7e-8 off
    loose.checks_kkt = True
    sol = loose.solve(x0, check=False)
    assert sol.status is Status.INACCURATE and "first-order conditions" in sol.message


@pytest.mark.parametrize("backend", ["daqp", "daqp-fast"])
def test_daqp_solutions_are_value_checked(backend: str, problems) -> None:
    """The issue's case: DAQP ``dual_tol = 1.0`` returned values off by 0.03 %, optimal."""
    from hcmpc.solvers.daqp_ import DaqpSolver
    from hcmpc.solvers.daqp_fast import DaqpFastSolver

    problem = problems["lq"]
    cls = {"daqp": DaqpSolver, "daqp-fast": DaqpFastSolver}[backend]
    loose = cls(problem, dual_tol=1.0, recall=False)  # around the option check
    default = build_solver(problem, backend)
    rng = np.random.default_rng(0)
    polished = 0
    scale = np.abs(problems["lq_x0"]).max() * 1.5
    for _ in range(150):
        x0 = rng.uniform(-1.0, 1.0, problem.nx) * scale
        ref, sol = default.solve(x0, check=False), loose.solve(x0, check=False)
        if ref.success and sol.success:
            assert abs(sol.value - ref.value) <= 1e-9 * max(1.0, abs(ref.value)), x0
            polished += sol.message.startswith("polished")
    assert polished  # the loose DAQP was wrong somewhere, and the check caught it


@pytest.mark.parametrize("backend, option, value", [
    ("ipopt", "ipopt.max_iter", 4294967298), ("ipopt", "max_iter", 4294967298),
    ("fatrop", "max_iter", 2**63 - 1), ("fatrop", "fatrop.max_iter", 2**63 - 1),
    ("daqp", "iter_limit", 2**31), ("daqp-fast", "iter_limit", 2**31),
    ("osqp", "max_iter", 2**40), ("sqp", "max_iter", INT_MAX + 1),
])
def test_integer_options_do_not_wrap(backend: str, option: str, value: int, problems) -> None:
    canonical = option if "." in option or backend != "ipopt" else f"ipopt.{option}"
    impl = get_backend(backend)
    key = canonical.partition(".")[2]
    opt = impl.options.get(canonical) or impl.passthrough_options.get(key)
    bound = min(INT_MAX, int(opt.le)) if opt.le is not None else INT_MAX
    with pytest.raises(ConfigError, match=rf"^solver\.options\.{re.escape(canonical)}: "
                                          rf"expected an integer <= {bound}"):
        build_solver(_problem(backend, problems), backend, **{option: value})


def _beyond(opt) -> list[float]:
    """Values just outside an option's declared range."""
    out = []
    if opt.le is not None:
        out.append(opt.le * 10 + 1)
    if opt.ge is not None:
        out.append(opt.ge - 1)
    elif opt.positive:
        out.append(0)
    if opt.kind == "int":
        out.append(INT_MAX + 1)
    return [int(v) if opt.kind == "int" else float(v) for v in out]


@pytest.mark.parametrize("option", sorted(get_backend("osqp").options))
def test_out_of_range_osqp_settings_are_refused_cleanly(option: str, problems) -> None:
    """OSQP's own validation once ended in an internal OSQPException (exit 1)."""
    opt = get_backend("osqp").options[option]
    if opt.kind not in ("int", "float"):
        pytest.skip("not a number")
    for value in _beyond(opt):
        with pytest.raises(ConfigError, match=rf"^solver\.options\.{option}: "):
            build_solver(problems["lq"], "osqp", **{option: value})
    inside = [v for v in (opt.ge, opt.le) if v is not None] or [1]
    for value in inside:  # the ends of the range build (OSQP accepts them)
        value = int(value) if opt.kind == "int" else float(value)
        if value == 0 and opt.kind == "float":
            continue
        build_solver(problems["lq"], "osqp", **{option: value})
