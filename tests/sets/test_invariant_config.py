"""``[sets.NAME] kind = "invariant"``: X1 computed at load time, reported, cached, validated."""

from __future__ import annotations

import copy
import logging

import numpy as np
import pytest

from hcmpc.checks import check_control_invariance
from hcmpc.config import load_config, parse_config
from hcmpc.exceptions import ConfigError
from hcmpc.sets.invariant import InvariantPolytope

BASE = {
    "model": {"kind": "linear", "A": [[1.0, 0.2], [0.0, 1.0]], "B": [[0.02], [0.2]]},
    "cost": {"Q": [10.0, 10.0], "R": [1.0]},
    "inputs": {"lower": [-2.0], "upper": [2.0]},
    "sets": {"X": {"lower": [-1.0, -2.0], "upper": [1.0, 2.0]},
             "X1": {"kind": "invariant", "within": "X"}},
    "horizon": {"N": 6, "Ntilde": 3},
}


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))


def with_sets(**sets):
    data = copy.deepcopy(BASE)
    data["sets"].update(sets)
    return data


def test_invariant_X1_passes_the_assumption_2_check() -> None:
    cfg = parse_config(BASE)
    X1 = cfg.problem.X1
    assert isinstance(X1, InvariantPolytope) and X1.name == "sets.X1"
    assert X1.result.maximal and X1.result.n_facets == X1.H.shape[0]
    check = check_control_invariance(cfg.problem)
    assert check.invariant is True and "computed as a control invariant set" in check.reason
    # the candidate itself is not invariant: the computation changed something
    box = parse_config(with_sets(X1="X"))
    assert check_control_invariance(box.problem).invariant is False


def test_kind_inferred_from_within_and_options_passed() -> None:
    cfg = parse_config(with_sets(X1={"within": "X", "max_iterations": 2, "inner_iterations": 5}))
    result = cfg.problem.X1.result
    assert result.iterations == 2 and not result.converged
    assert check_control_invariance(cfg.problem).invariant is True


def test_result_is_reported_at_load_time(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="hcmpc.config"):
        parse_config(BASE)
    lines = [r.getMessage() for r in caplog.records if "control invariant subset" in r.getMessage()]
    assert len(lines) == 1
    assert "sets.X1" in lines[0] and "facets" in lines[0] and "iterations" in lines[0]
    assert "area" in lines[0]


def test_second_load_uses_the_cache() -> None:
    parse_config(BASE)
    again = parse_config(BASE)
    assert again.problem.X1.result.from_cache


@pytest.mark.parametrize("X1, field, match", [
    ({"kind": "invariant"}, "sets.X1.within", "missing required key"),
    ({"kind": "invariant", "within": "nope"}, "sets.X1.within", "no set named 'nope'"),
    ({"kind": "invariant", "within": "domain"}, "sets.X1.within", "unbounded"),
    ({"kind": "invariant", "within": 3}, "sets.X1.within", "name of a set"),
    ({"kind": "invariant", "within": "ball"}, "sets.X1.within", "polyhedral"),
    ({"kind": "invariant", "within": "X", "max_facets": 0}, "sets.X1.max_facets", ">= 2"),
    ({"kind": "invariant", "within": "X", "max_iter": 3}, "sets.X1.max_iter", "unknown key"),
    ({"kind": "invariant", "within": "open"}, "sets.X1.within", "unbounded"),
])
def test_config_errors_name_the_field(X1, field: str, match: str) -> None:
    data = with_sets(X1=X1, ball={"kind": "norm-bound", "radius": 1.0},
                     open={"lower": [-1.0, -np.inf], "upper": [1.0, 1.0]})
    with pytest.raises(ConfigError, match=match) as info:
        parse_config(data)
    assert info.value.field == field


def test_nonlinear_model_is_out_of_scope() -> None:
    data = with_sets()
    data["model"] = {"kind": "quadrotor"}
    data.pop("cost")
    data.pop("inputs")
    data["sets"] = {"X": {"lower": [-1.0] * 12, "upper": [1.0] * 12},
                    "X1": {"kind": "invariant", "within": "X"}}
    with pytest.raises(ConfigError, match="out of scope") as info:
        parse_config(data)
    assert info.value.field == "sets.X1"


def test_empty_invariant_set_is_a_config_error() -> None:
    data = {"model": {"kind": "linear", "A": [[2.0]], "B": [[1.0]]},
            "cost": {"Q": [1.0], "R": [1.0]}, "inputs": {"lower": [0.0], "upper": [0.0]},
            "sets": {"X": {"lower": [1.0], "upper": [2.0]},
                     "X1": {"kind": "invariant", "within": "X"}},
            "horizon": {"N": 3, "Ntilde": 2}}
    with pytest.raises(ConfigError, match="no control invariant set") as info:
        parse_config(data)
    assert info.value.field == "sets.X1"


def test_shipped_workflow_example() -> None:
    cfg = load_config("double-integrator-invariant")
    assert isinstance(cfg.problem.X1, InvariantPolytope) and cfg.problem.X1.result.maximal
    assert cfg.problem.X1.contains(cfg.simulation.x0)
    assert check_control_invariance(cfg.problem).invariant is True


@pytest.mark.parametrize("a", [1e308, 1e200, -1e15])
def test_invariance_check_of_huge_numbers_is_not_decided(a: float) -> None:
    """A = [[1e308]] used to end in a linprog ValueError traceback."""
    data = {"model": {"kind": "linear", "A": [[a]], "B": [[1.0]]},
            "cost": {"Q": [1.0], "R": [1.0]}, "inputs": {"lower": [-1.0], "upper": [1.0]},
            "sets": {"X1": {"lower": [-5.0], "upper": [5.0]}}, "horizon": {"N": 3, "Ntilde": 2}}
    check = check_control_invariance(parse_config(data).problem)
    assert check.invariant is None and check.reason.startswith("not decided")
    assert "rescale" in check.reason
