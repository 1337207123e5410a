"""``hcmpc invariant`` and ``hcmpc certify`` on a config whose X1 is ``kind = "invariant"``."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hcmpc.checks import check_control_invariance
from hcmpc.cli.main import main
from hcmpc.config import parse_config
from hcmpc.sets import Polytope

CONFIG = """
[model]
kind = "linear"
A = [[1.0, 0.2], [0.0, 1.0]]
B = [[0.02], [0.2]]
[cost]
Q = [10.0, 10.0]
R = [1.0]
[inputs]
lower = [-2.0]
upper = [2.0]
[sets.X]
lower = [-1.0, -2.0]
upper = [1.0, 2.0]
[sets.X1]
kind = "invariant"
within = "X"
[sets.X2]
lower = [-3.0, -3.0]
upper = [3.0, 3.0]
[horizon]
N = 4
Ntilde = 2
[simulation]
x0 = [-0.8, 0.5]
steps = 20
"""


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture
def config(tmp_path) -> Path:
    path = tmp_path / "di.toml"
    path.write_text(CONFIG)
    return path


def test_toml_output_pastes_into_a_config(config, capsys) -> None:
    assert main(["invariant", str(config), "--within", "X"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# control invariant subset of sets.X: maximal")
    table = tomllib.loads(out)["sets"]["X1"]
    P = Polytope(table["H"], table["h"])
    data = tomllib.loads(CONFIG)
    data["sets"]["X1"] = table
    cfg = parse_config(data)
    assert check_control_invariance(cfg.problem).invariant is True
    assert P.H.shape[0] == cfg.problem.X1.H.shape[0]


def test_json_output_and_files(config, tmp_path, capsys) -> None:
    out_json, out_toml, fig = tmp_path / "r.json", tmp_path / "r.toml", tmp_path / "sets.png"
    rc = main(["invariant", str(config), "--within", "X", "--json", "--out", str(out_json),
               "--plot", str(fig)])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert {"H", "h", "iterations", "converged", "maximal", "n_facets"} <= set(data)
    assert data["converged"] and data["maximal"] and data["n_facets"] == len(data["h"])
    assert json.loads(out_json.read_text())["h"] == data["h"]
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["invariant", str(config), "--within", "X", "--out", str(out_toml),
                 "--name", "safe"]) == 0
    table = tomllib.loads(out_toml.read_text())["sets"]["safe"]
    np.testing.assert_allclose(table["h"], data["h"])
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files


@pytest.mark.parametrize("argv, match", [
    (["--within", "nope"], "--within: no set named 'nope'"),
    (["--within", "X", "--max-facets", "1"], "--max-facets"),
    (["--within", "X2", "--tol", "0.5"], "--tol"),
])
def test_errors_exit_2_with_one_line(config, capsys, argv, match) -> None:
    assert main(["invariant", str(config), *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err


def test_plot_needs_two_dimensions(tmp_path, capsys) -> None:
    path = tmp_path / "scalar.toml"
    path.write_text("[model]\nkind = 'linear'\nA = [[1.5]]\nB = [[1.0]]\n"
                    "[inputs]\nlower = [-1.0]\nupper = [1.0]\n"
                    "[sets.X]\nlower = [-5.0]\nupper = [5.0]\n")
    assert main(["invariant", str(path), "--within", "X", "--plot", str(tmp_path / "f.png")]) == 2
    assert "2-D" in capsys.readouterr().err
    assert main(["invariant", str(path), "--within", "X", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert sorted(data["h"]) == pytest.approx([2.0, 2.0])  # ubar / (a - 1)


def test_nonlinear_model_says_out_of_scope(capsys) -> None:
    assert main(["invariant", "quadrotor", "--within", "X1"]) == 2
    assert "out of scope" in capsys.readouterr().err


def test_certify_runs_without_the_invariance_warning(config, capsys) -> None:
    box = config.with_name("box.toml")
    box.write_text(CONFIG.replace('kind = "invariant"\nwithin = "X"',
                                  "lower = [-1.0, -2.0]\nupper = [1.0, 2.0]"))
    assert main(["simulate", str(box)]) == 0  # the candidate box: warned
    assert "not control invariant" in capsys.readouterr().err
    # a posteriori along the closed loop from x0: the cheapest certification mode
    assert main(["certify", str(config), "--mode", "a-posteriori", "--no-baseline"]) == 0
    captured = capsys.readouterr()
    assert "not control invariant" not in captured.err
    assert "certificates:" in captured.out


def test_plot_axes_carry_the_model_state_names(tmp_path, monkeypatch, capsys) -> None:
    """Issue 29: the axes read x[0], x[1] whatever ``[model] states`` said."""
    from hcmpc.cli import _invariant

    drawn: list = []
    real = _invariant.invariant_figure

    def spy(*args, **kwargs):
        drawn.append(real(*args, **kwargs))
        return drawn[-1]

    monkeypatch.setattr(_invariant, "invariant_figure", spy)
    named = tmp_path / "named.toml"
    named.write_text(CONFIG.replace('kind = "linear"\n', 'kind = "linear"\n'
                                    'states = ["position", "velocity"]\n', 1))
    fig = tmp_path / "named.png"
    assert main(["invariant", str(named), "--within", "X", "--plot", str(fig)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = drawn[-1].axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("position", "velocity")
    plain = tmp_path / "di.toml"
    plain.write_text(CONFIG)
    assert main(["invariant", str(plain), "--within", "X", "--plot", str(fig)]) == 0
    assert (drawn[-1].axes[0].get_xlabel(), drawn[-1].axes[0].get_ylabel()) == ("x[0]", "x[1]")


@pytest.mark.parametrize("within, said", [
    ("X3", "no set named 'X3' (did you mean 'X'?); --within takes one of the config's sets: "
           "X, X1, X2"),
    ("domain", "'domain' is unbounded; --within takes one of the config's sets: X, X1, X2"),
])
def test_within_suggests_the_valid_names_never_domain(config, capsys, within, said) -> None:
    assert main(["invariant", str(config), "--within", within]) == 2
    err = capsys.readouterr().err
    assert err == f"hcmpc: error: --within: {said}\n"
    assert within == "domain" or "domain" not in err  # not a valid candidate set
