"""Maximal robust control invariant sets (``control_invariant_set(..., disturbance=W)``).

``x+ = A x + B u + w``, ``w in W``: the pre-set recursion with the Pontryagin difference
``Omega ⊖ W``. Checked against the closed form of scalar systems and, in two dimensions,
against an independent robust check (scipy's linprog: one input per vertex that keeps the
successor in the set for every corner of W), without hcmpc's polyhedral code.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
from polytope_vertices import brute_vertices
import pytest
from scipy.optimize import linprog

from hcmpc.cli.main import main
from hcmpc.config import load_config
from hcmpc.exceptions import ConfigError
from hcmpc.models import LinearDynamics
from hcmpc.sets import Box
from hcmpc.sets.invariant import InvariantSetError, control_invariant_set

ROOT = Path(__file__).resolve().parents[2]
MSD = ROOT / "examples" / "mass_spring_damper.toml"
W_MSD = "[disturbance]\nlower = [-0.005, -0.02]\nupper = [0.005, 0.02]\n"


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))


def robust_margin(A, B, H, h, u_lo, u_hi, w_lo, w_hi) -> float:
    """Worst over the vertices v of min_u max_{i, corner w} (H (A v + B u + w) - h)_i."""
    corners = np.array(list(itertools.product(*zip(w_lo, w_hi))))
    nu = B.shape[1]
    worst = -np.inf
    for v in brute_vertices(H, h):
        rows = [np.hstack([H @ B, -np.ones((H.shape[0], 1))]) for _ in corners]
        rhs = [h - H @ (A @ v + w) for w in corners]
        res = linprog(np.r_[np.zeros(nu), 1.0], A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                      bounds=[*zip(u_lo, u_hi), (-10.0, None)])
        assert res.status == 0
        worst = max(worst, res.fun)
    return worst


@pytest.mark.parametrize(("a", "w_lo", "w_hi"), [(1.5, -0.2, 0.2), (1.5, -0.2, 0.4),
                                                 (1.2, -0.05, 0.1), (2.0, 0.0, 0.3)])
def test_scalar_robust_set_is_the_closed_form(a: float, w_lo: float, w_hi: float) -> None:
    # x+ = a x + u + w, |u| <= 1, X = [-5, 5]: [-s, r] is robustly invariant iff
    # a r - 1 + w_hi <= r and -a s + 1 + w_lo >= -s (a > 1), so the maximal set is
    # [-(1 + w_lo) / (a - 1), (1 - w_hi) / (a - 1)]
    result = control_invariant_set(LinearDynamics([[a]], [[1.0]]), Box([-5.0], [5.0]),
                                   Box([-1.0], [1.0]), disturbance=Box([w_lo], [w_hi]))
    assert result.robust and result.maximal and result.verified
    lo, hi = sorted(result.h[i] / result.H[i, 0] for i in range(2))
    assert hi == pytest.approx((1.0 - w_hi) / (a - 1.0), rel=1e-7)
    assert lo == pytest.approx(-(1.0 + w_lo) / (a - 1.0), rel=1e-7)
    assert "maximal robust control invariant subset of X" in result.reason


def test_a_two_state_robust_set_passes_the_independent_check_and_lies_in_the_nominal() -> None:
    A = np.array([[1.0, 0.2], [0.0, 1.0]])
    B = np.array([[0.02], [0.2]])
    X, U = Box([-1.0, -2.0], [1.0, 2.0]), Box([-2.0], [2.0])
    w_lo, w_hi = np.array([-0.01, -0.05]), np.array([0.02, 0.05])
    robust = control_invariant_set(LinearDynamics(A, B), X, U, disturbance=Box(w_lo, w_hi))
    nominal = control_invariant_set(LinearDynamics(A, B), X, U)
    assert robust.robust and robust.maximal and not nominal.robust
    assert robust_margin(A, B, robust.H, robust.h, [-2.0], [2.0], w_lo, w_hi) <= 1e-7
    # robustness is a real restriction here: the nominal set is not robustly invariant
    assert robust_margin(A, B, nominal.H, nominal.h, [-2.0], [2.0], w_lo, w_hi) > 1e-3
    V = brute_vertices(robust.H, robust.h)
    assert np.all(nominal.H @ V.T <= nominal.h[:, None] + 1e-8)
    assert robust.volume < nominal.volume


def test_too_large_a_disturbance_leaves_no_robust_set() -> None:
    with pytest.raises(InvariantSetError, match="no robust control invariant set.*shrink W"):
        control_invariant_set(LinearDynamics([[1.5]], [[1.0]]), Box([-5.0], [5.0]),
                              Box([-1.0], [1.0]), disturbance=Box([-1.2], [1.2]))
    with pytest.raises(ConfigError, match="unbounded") as err:
        control_invariant_set(LinearDynamics([[1.5]], [[1.0]]), Box([-5.0], [5.0]),
                              Box([-1.0], [1.0]), disturbance=Box([-np.inf], [1.0]))
    assert err.value.field == "disturbance"


def test_the_cache_tells_a_robust_set_from_the_nominal_one() -> None:
    args = (LinearDynamics([[1.5]], [[1.0]]), Box([-5.0], [5.0]), Box([-1.0], [1.0]))
    nominal = control_invariant_set(*args, cache=True)
    robust = control_invariant_set(*args, cache=True, disturbance=Box([-0.2], [0.2]))
    again = control_invariant_set(*args, cache=True, disturbance=Box([-0.2], [0.2]))
    assert not robust.from_cache and again.from_cache and again.robust
    assert np.allclose(again.h, robust.h) and not np.allclose(nominal.h, robust.h)


def test_the_cli_computes_the_robust_set_of_the_configs_disturbance(tmp_path: Path,
                                                                   capsys) -> None:
    path = tmp_path / "msd.toml"
    path.write_text(MSD.read_text() + "\n" + W_MSD)
    out = tmp_path / "X1.toml"
    assert main(["invariant", str(path), "--within", "X1", "--disturbance", "--out",
                 str(out)]) == 0
    assert capsys.readouterr().out.startswith(
        "# robust control invariant (for every w in [disturbance])")
    # the printed table pastes into the config as its X1
    head, _, _ = MSD.read_text().partition("# |x0| <= 1")
    pasted = tmp_path / "pasted.toml"
    pasted.write_text(head + out.read_text() + "\n[sets.X2]\nlower = [-2.0, -2.0]\n"
                      "upper = [2.0, 2.0]\n[horizon]\nN = 10\nNtilde = 4\n")
    cfg = load_config(pasted)
    X1, model = cfg.problem.X1, cfg.ocp.dynamics
    assert robust_margin(model.A, model.B, X1.H, X1.h, [-2.0], [2.0], [-0.005, -0.02],
                         [0.005, 0.02]) <= 1e-7
    assert main(["invariant", str(path), "--within", "X1", "--disturbance", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robust"] is True
    assert main(["invariant", str(MSD), "--within", "X1", "--disturbance"]) == 2
    assert "--disturbance: needs a [disturbance] table" in capsys.readouterr().err
    path.write_text(MSD.read_text() + "\n[disturbance]\nstd = [0.1, 0.1]\n")
    assert main(["invariant", str(path), "--within", "X1", "--disturbance"]) == 2
    assert "disturbance.kind: a robust invariant set needs a bounded" in \
        capsys.readouterr().err
