"""The TOML schema: every documented key builds the object the core expects."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.checks import check_control_invariance
from hcmpc.config import (
    Config,
    builtin_configs,
    load_config,
    parse_config,
    resolve_config_path,
)
from hcmpc.examples import double_integrator, quadrotor, scalar
from hcmpc.exceptions import ConfigError
from hcmpc.models import ContinuousDynamics, GeneralCost, LinearDynamics, NonlinearDynamics
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import (
    Box,
    CBFConstraint,
    Intersection,
    KeepOutBall,
    NonlinearConstraint,
    NormBound,
    Polytope,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SCALAR_TEXT = (EXAMPLES / "scalar.toml").read_text()
V_5_3_AT_5 = 409.8377281947

ISSUE_BLOCK = """\
[model]
kind = "linear"
A = [[1.5]]
B = [[1.0]]
[cost]
Q = [[1.0]]
R = [[16.0]]
[inputs]
lower = [-5.0]
upper = [5.0]
[sets.X1]
lower = [-5.0]
upper = [5.0]
[sets.X2]
lower = [-15.0]
upper = [15.0]
[horizon]
N = 5
Ntilde = 3
[simulation]
x0 = [5.0]
steps = 200
"""


def scalar_dict() -> dict:
    return tomllib.loads(SCALAR_TEXT)


def with_(base: dict, **tables: object) -> dict:
    out = {k: v for k, v in base.items()}
    for key, value in tables.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = value
    return out


# -- the issue's block and the shipped examples -------------------------------
def test_scalar_example_is_the_issue_block() -> None:
    assert SCALAR_TEXT == ISSUE_BLOCK


def test_issue_block_parses_to_the_scalar_problem() -> None:
    cfg = parse_config(tomllib.loads(ISSUE_BLOCK))
    ref = scalar.problem(5, 3)
    p = cfg.problem
    assert isinstance(p, HCMPCProblem) and isinstance(p.dynamics, LinearDynamics)
    assert (p.N, p.Ntilde) == (5, 3)
    np.testing.assert_array_equal(p.dynamics.A, ref.dynamics.A)
    np.testing.assert_array_equal(p.dynamics.B, ref.dynamics.B)
    np.testing.assert_array_equal(p.cost.Q, ref.cost.Q)
    np.testing.assert_array_equal(p.cost.R, ref.cost.R)
    assert isinstance(p.X1, Box) and isinstance(p.X2, Box) and isinstance(p.inputs, Box)
    assert p.X1.lower.tolist() == [-5.0] and p.X2.upper.tolist() == [15.0]
    assert p.inclusion_checked
    assert cfg.simulation.steps == 200 and cfg.simulation.x0.tolist() == [5.0]
    assert cfg.ocp.name == "HC(N=5, Ntilde=3)"
    value = cfg.run.controller().solve(cfg.simulation.x0).value
    assert value == pytest.approx(V_5_3_AT_5, rel=1e-10)


def test_shipped_configs_match_examples_folder() -> None:
    shipped = builtin_configs()
    for path in EXAMPLES.glob("*.toml"):
        assert path.stem in shipped, path.name
        assert shipped[path.stem].read_text() == path.read_text(), path.name


@pytest.mark.parametrize("name", sorted(p.stem for p in EXAMPLES.glob("*.toml")))
def test_every_example_parses(name: str) -> None:
    cfg = load_config(EXAMPLES / f"{name}.toml")
    assert isinstance(cfg, Config)
    assert cfg.simulation.x0 is not None


def test_builtin_names_resolve() -> None:
    for spec in ("scalar", "double-integrator", "double_integrator", "scalar.toml"):
        assert resolve_config_path(spec).is_file()
    assert resolve_config_path(EXAMPLES / "scalar.toml") == EXAMPLES / "scalar.toml"


def test_double_integrator_toml_is_the_python_example() -> None:
    cfg = load_config(EXAMPLES / "double_integrator.toml")
    ref = double_integrator.problem(20, 10)
    p = cfg.problem
    np.testing.assert_allclose(p.dynamics.A, ref.dynamics.A, atol=1e-15)
    np.testing.assert_allclose(p.dynamics.B, ref.dynamics.B, atol=1e-15)
    np.testing.assert_array_equal(p.cost.Q, ref.cost.Q)
    np.testing.assert_array_equal(p.cost.R, ref.cost.R)
    assert isinstance(p.X1, Intersection)
    velocity, cbf = p.X1.parts
    assert velocity is p.X2  # the reference gives the same object
    assert isinstance(cbf, CBFConstraint) and cbf.gamma == 0.8
    np.testing.assert_allclose(cbf.a, double_integrator.CBF_A, atol=1e-15)
    np.testing.assert_allclose(cbf.b, double_integrator.CBF_B, atol=1e-15)
    np.testing.assert_array_equal(cfg.simulation.x0, double_integrator.X0)
    assert cfg.certify.mode == "a-posteriori"
    x0 = double_integrator.X0
    v_cfg = cfg.run.controller().solve(x0).value
    v_ref = HCMPC(ref).solve(x0).value
    assert v_cfg == pytest.approx(v_ref, rel=1e-9)


def test_quadrotor_toml_parses_without_solving() -> None:
    cfg = load_config("quadrotor")
    p = cfg.problem
    assert cfg.model_kind == "quadrotor"
    assert (p.nx, p.nu, p.N, p.Ntilde) == (12, 4, 17, 2)
    assert isinstance(p.dynamics, ContinuousDynamics)
    assert p.X2 is None
    assert isinstance(p.X1, Intersection)
    assert cfg.solver.backend == "ipopt"
    np.testing.assert_array_equal(cfg.simulation.x0, quadrotor.X0)
    assert cfg.simulation.steps == 100


# -- built-in kinds and overrides ---------------------------------------------
def test_builtin_kind_supplies_everything() -> None:
    cfg = parse_config({"model": {"kind": "scalar"}})
    assert (cfg.problem.N, cfg.problem.Ntilde) == (5, 3)
    assert cfg.simulation.x0.tolist() == [5.0]
    value = cfg.run.controller().solve([5.0]).value
    assert value == pytest.approx(V_5_3_AT_5, rel=1e-10)


def test_builtin_kind_overrides() -> None:
    cfg = parse_config({
        "model": {"kind": "scalar"},
        "cost": {"R": [[4.0]]},
        "sets": {"X1": {"lower": [-4.0], "upper": [4.0]}, "X2": "domain"},
        "horizon": {"N": 7, "Ntilde": 2},
        "simulation": {"x0": [1.0], "steps": 5},
    })
    p = cfg.problem
    assert p.cost.Q.tolist() == [[1.0]] and p.cost.R.tolist() == [[4.0]]
    assert p.X1.upper.tolist() == [4.0] and p.X2 is None
    assert (p.N, p.Ntilde) == (7, 2)


def test_builtin_variants() -> None:
    cfg = parse_config({"model": {"kind": "double-integrator", "variant": "speed-limit"}})
    assert len(cfg.problem.X1.parts) == 3
    cfg = parse_config({"model": {"kind": "quadrotor", "variant": "fully-constrained"}})
    assert cfg.problem.X2 is cfg.problem.X1
    with pytest.raises(ConfigError, match=r"model\.variant: expected one of 'paper'"):
        parse_config({"model": {"kind": "scalar", "variant": "speed-limit"}})


def test_builtin_sets_can_be_referenced() -> None:
    cfg = parse_config({"model": {"kind": "quadrotor"}, "sets": {"X2": "X1"}})
    assert cfg.problem.X2 is cfg.problem.X1


# -- sets ----------------------------------------------------------------------
def test_polytope_and_input_polytope() -> None:
    data = with_(
        scalar_dict(),
        inputs={"H": [[1.0], [-1.0]], "h": [5.0, 5.0]},
        sets={"X1": {"kind": "polytope", "H": [[1.0], [-1.0]], "h": [5.0, 5.0]},
              "X2": {"H": [[1.0], [-1.0]], "h": [15.0, 15.0]}},
    )
    cfg = parse_config(data)
    assert isinstance(cfg.problem.X1, Polytope) and isinstance(cfg.problem.inputs, Polytope)
    value = cfg.run.controller().solve([5.0]).value
    assert value == pytest.approx(V_5_3_AT_5, rel=1e-9)


def test_intersection_as_array_of_tables() -> None:
    text = SCALAR_TEXT.replace(
        "[sets.X1]\nlower = [-5.0]\nupper = [5.0]\n",
        "[[sets.X1.parts]]\nlower = [-5.0]\nupper = [inf]\n"
        "[[sets.X1.parts]]\nkind = \"polytope\"\nH = [[1.0]]\nh = [5.0]\n",
    )
    cfg = parse_config(tomllib.loads(text))
    X1 = cfg.problem.X1
    assert isinstance(X1, Intersection) and [type(p) for p in X1.parts] == [Box, Polytope]
    assert X1.parts[0].name == "sets.X1.parts[0]"
    assert cfg.run.controller().solve([5.0]).value == pytest.approx(V_5_3_AT_5, rel=1e-9)


def test_nonlinear_sets(tmp_path: Path) -> None:
    (tmp_path / "cfg_sets_mod.py").write_text(
        "def g(x):\n    return x[0] ** 2 - 25.0\n\ndef h(x):\n    return 5.0 - x[0]\n"
    )
    text = """
[model]
kind = "linear"
A = [[1.0, 0.1], [0.0, 1.0]]
B = [[0.0], [0.1]]
[cost]
Q = [1.0, 1.0]
R = [1.0]
[inputs]
lower = [-1.0]
upper = [1.0]
[sets.ball]
kind = "keep-out"
center = [3.0]
radius = 0.5
margin = 0.01
[sets.speed]
kind = "norm-bound"
C = [[0.0, 1.0]]
radius = 2.0
[sets.g]
kind = "nonlinear"
g = "cfg_sets_mod:g"
[sets.barrier]
kind = "cbf"
gamma = 0.5
h = "cfg_sets_mod:h"
[sets.X1]
parts = ["ball", "speed", "g", "barrier"]
[horizon]
N = 4
Ntilde = 2
"""
    path = tmp_path / "nl.toml"
    path.write_text(text)
    cfg = load_config(path)
    ball, speed, g, barrier = cfg.problem.X1.parts
    assert isinstance(ball, KeepOutBall) and ball.C.tolist() == [[1.0, 0.0]]
    assert isinstance(speed, NormBound) and speed.radius == 2.0
    assert isinstance(g, NonlinearConstraint)
    assert isinstance(barrier, CBFConstraint) and not barrier.is_affine
    assert cfg.problem.X2 is None
    assert np.diag(cfg.problem.cost.Q).tolist() == [1.0, 1.0]
    assert not cfg.ocp.is_linear_quadratic


def test_schedule_builds_an_optimal_control_problem() -> None:
    cfg = load_config(EXAMPLES / "scalar_schedule.toml")
    assert cfg.problem is None and not cfg.is_hc
    segs = cfg.ocp.schedule.segments
    assert [(s.label, s.length) for s in segs] == [("X1", 2), ("middle", 2), ("X2", 1)]
    assert cfg.ocp.N == 5
    mpc = cfg.run.controller()  # the schedule's MPC controller (its settings from the spec)
    assert type(mpc).__name__ == "MPC" and mpc.problem is cfg.ocp
    with pytest.raises(ConfigError, match="K-segment"):
        cfg.run.controller(6, 3)  # horizons need the two-horizon form


def test_schedule_with_domain_and_inline_set() -> None:
    data = with_(scalar_dict(), horizon=None, schedule=[
        {"set": "X1", "length": 2},
        {"set": {"lower": [-8.0], "upper": [8.0]}, "length": 1, "label": "mid"},
        {"set": "domain", "length": 2},
    ])
    cfg = parse_config(data)
    segs = cfg.ocp.schedule.segments
    assert segs[2].constraint is None and segs[1].label == "mid"


# -- models --------------------------------------------------------------------
USER_MODULE = '''
import numpy as np
from hcmpc.examples import scalar
from hcmpc.models import LinearDynamics

def problem(N=5, Ntilde=3):
    return scalar.problem(N, Ntilde)

def dynamics(a=1.5):
    return LinearDynamics(np.array([[a]]), np.array([[1.0]]))

def ode(x, u):
    return -x + u

def step(x, u):
    return 0.5 * x + u

def cost(x, u):
    return x[0] ** 2 + u[0] ** 2
'''


@pytest.fixture
def user_dir(tmp_path: Path) -> Path:
    (tmp_path / "cfg_user_mod.py").write_text(USER_MODULE)
    return tmp_path


def _write(folder: Path, text: str) -> Path:
    path = folder / "model.toml"
    path.write_text(text)
    return path


def test_user_model_returning_a_problem(user_dir: Path) -> None:
    path = _write(user_dir, '[model]\nkind = "cfg_user_mod:problem"\n[model.params]\nN = 6\n'
                            '[horizon]\nNtilde = 2\n')
    cfg = load_config(path)
    assert (cfg.problem.N, cfg.problem.Ntilde) == (6, 2)


def test_user_model_returning_dynamics(user_dir: Path) -> None:
    body = SCALAR_TEXT.replace('kind = "linear"\nA = [[1.5]]\nB = [[1.0]]',
                               'kind = "cfg_user_mod:dynamics"\nparams = { a = 1.5 }')
    cfg = load_config(_write(user_dir, body))
    assert cfg.run.controller().solve([5.0]).value == pytest.approx(V_5_3_AT_5, rel=1e-10)


def test_continuous_and_nonlinear_kinds(user_dir: Path) -> None:
    tail = SCALAR_TEXT.split("[cost]")[1]
    cont = ('[model]\nkind = "continuous"\nf = "cfg_user_mod:ode"\nnx = 1\nnu = 1\ndt = 0.1\n'
            'substeps = 4\n[cost]' + tail)
    cfg = load_config(_write(user_dir, cont))
    dyn = cfg.problem.dynamics
    assert isinstance(dyn, ContinuousDynamics) and dyn.substeps == 4 and dyn.dt == 0.1
    assert dyn.step([1.0], [0.0])[0] == pytest.approx(np.exp(-0.1), rel=1e-6)
    disc = ('[model]\nkind = "nonlinear"\nf = "cfg_user_mod:step"\nnx = 1\nnu = 1\n[cost]'
            '\nl = "cfg_user_mod:cost"\n[inputs]' + tail.split("[inputs]")[1])
    cfg = load_config(_write(user_dir, disc))
    assert isinstance(cfg.problem.dynamics, NonlinearDynamics)
    assert isinstance(cfg.problem.cost, GeneralCost)


# -- settings ------------------------------------------------------------------
def test_solver_and_certify_sections() -> None:
    data = with_(
        scalar_dict(),
        solver={"backend": "daqp", "aux_backend": "daqp", "options": {"primal_tol": 1e-9}},
        certify={"mode": "a-posteriori", "sigma": [0.4, 0.9, 0.6, 0.9], "delta": "holdability",
                 "holdability_c": 6.53, "epsilon": 5.0, "threshold": 1e-6, "steps": 50},
    )
    cfg = parse_config(data)
    assert cfg.solver.options == {"primal_tol": 1e-9}
    c = cfg.certify
    assert (c.mode, c.sigma, c.delta, c.holdability_c, c.epsilon, c.threshold, c.steps) == (
        "a-posteriori", (0.4, 0.9, 0.6, 0.9), "holdability", 6.53, 5.0, 1e-6, 50
    )
    mpc = cfg.run.controller()
    assert mpc.backend == "daqp" and mpc.options == {"primal_tol": 1e-9}


def test_overrides() -> None:
    cfg = load_config("scalar", {"horizon": {"N": 11, "Ntilde": 4},
                                 "simulation": {"x0": [-4.4], "steps": 3}})
    assert (cfg.problem.N, cfg.problem.Ntilde) == (11, 4)
    assert cfg.simulation.x0.tolist() == [-4.4] and cfg.simulation.steps == 3


def test_simulate_from_config() -> None:
    cfg = load_config("scalar")
    res = simulate(cfg.run.controller(), cfg.simulation.x0, cfg.simulation.steps)
    assert res.success and res.value_initial == pytest.approx(V_5_3_AT_5, rel=1e-10)


# -- Assumption 2 check -------------------------------------------------------
def test_invariance_scalar() -> None:
    check = check_control_invariance(scalar.problem())
    assert check.invariant is True and check.method == "interval-endpoints"
    assert check.vertices == 2


def test_invariance_fails_with_small_U() -> None:
    cfg = parse_config(with_(scalar_dict(), inputs={"lower": [-1.0], "upper": [1.0]}))
    check = check_control_invariance(cfg.problem)
    assert check.invariant is False
    assert abs(check.witness[0]) == 5.0
    assert check.margin == pytest.approx(1.5)  # 1.5 * 5 - 1 = 6.5 > 5
    assert "no input in U keeps A x + B u in X1" in check.reason


def test_invariance_polytope_2d() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.0], [0.1]])
    base = {"model": {"kind": "linear", "A": A.tolist(), "B": B.tolist()},
            "cost": {"Q": [1.0, 1.0], "R": [1.0]},
            "inputs": {"lower": [-1.0], "upper": [1.0]},
            "horizon": {"N": 4, "Ntilde": 2}}
    # the position-velocity box is not invariant: at (1, 1) the position keeps growing
    box = parse_config({**base, "sets": {"X1": {"lower": [-1.0, -1.0], "upper": [1.0, 1.0]}}})
    check = check_control_invariance(box.problem)
    assert check.invariant is False and check.method == "polytope-vertices"
    # the segment {v = 0, |p| <= 1} is invariant: u = 0 keeps every state where it is
    seg = parse_config({**base, "sets": {"X1": {"lower": [-1.0, 0.0], "upper": [1.0, 0.0]}}})
    assert check_control_invariance(seg.problem).invariant is True


def test_invariance_not_applicable() -> None:
    assert check_control_invariance(double_integrator.problem()).invariant is None  # CBF
    assert check_control_invariance(quadrotor.problem()).invariant is None  # nonlinear
    unb = parse_config(with_(scalar_dict(), sets={"X1": {"lower": [-5.0], "upper": [np.inf]}}))
    result = check_control_invariance(unb.problem)
    assert result.invariant is None and "unbounded" in result.reason
    assert set(result.to_dict()) == {"invariant", "reason", "method", "witness", "margin", "vertices"}
