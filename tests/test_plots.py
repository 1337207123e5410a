"""Figures of the real sets (hcmpc.plots): polygons, input limits, names, legends."""

from __future__ import annotations

import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.config import load_config, parse_config
from hcmpc.exceptions import ConfigError
from hcmpc.plots import bench_figure, closed_loop_figure, polygon_of
from hcmpc.sets import Box, Polytope


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_polygon_of_a_polytope_is_its_boundary_in_order():
    square = polygon_of(Box([-1.0, -2.0], [1.0, 2.0]))
    assert square.shape == (4, 2) and _area(square) == pytest.approx(8.0)
    H = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]]
    cut = polygon_of(Polytope(H, [1.0, 1.0, 1.0, 1.0, 1.0]))  # the square minus a corner
    assert cut.shape == (5, 2) and _area(cut) == pytest.approx(3.5)
    assert polygon_of(Box([-1.0], [1.0])) is None  # not 2-D


def test_closed_loop_figure_draws_polygons_limits_and_config_names():
    cfg = load_config("mass-spring-damper")
    assert cfg.state_names == ("position [m]", "velocity [m/s]")
    assert cfg.input_names == ("force [N]",)
    run = simulate(HCMPC(cfg.problem), cfg.simulation.x0, 40)
    fig = closed_loop_figure(run, cfg.problem, state_names=cfg.state_names,
                             input_names=cfg.input_names)
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes[:2]] == list(cfg.state_names)
    phase = axes[-1]
    assert phase.get_xlabel() == "position [m]" and len(phase.patches) == 2  # X2 and X1 polygons
    labels = fig.legends[0].get_texts()
    names = {t.get_text() for t in labels}
    assert {"input limits (U)", "X1 (near term), polygon", "force [N]"} <= names
    assert "X1 (near term) bounding box" in names  # a polytope X1's band says what it is
    limits = [ln for ln in axes[2].get_lines() if ln.get_linestyle() == "--"]
    assert sorted(ln.get_ydata()[0] for ln in limits) == [-2.0, 2.0]


def test_wrong_names_are_config_errors():
    base = {"model": {"kind": "linear", "A": [[1.0]], "B": [[1.0]]},
            "cost": {"Q": 1.0, "R": 1.0}, "inputs": {"lower": [-1.0], "upper": [1.0]},
            "sets": {"X1": {"lower": [-1.0], "upper": [1.0]}}, "horizon": {"N": 3, "Ntilde": 2}}
    base["model"]["states"] = ["p", "q"]
    with pytest.raises(ConfigError, match="^model.states: expected 1 distinct names"):
        parse_config(base)
    base["model"]["states"] = [1]
    with pytest.raises(ConfigError, match="^model.states: expected an array of non-empty"):
        parse_config(base)


def test_bench_figure_has_a_legend_for_bar_and_whisker():
    result = {"benchmark": "b", "variants": {"v": {}},
              "results": {"hcmpc-daqp": {"median_ms": 0.1, "max_ms": 1.0}}}
    ax = bench_figure(result).axes[0]
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"median (bar)",
                                                                   "max (whisker)"}


def test_certificate_map_outlines_a_polytope_X1_and_uses_the_names():
    from hcmpc.plots import certificate_ratio_figure

    cfg = load_config("mass-spring-damper")
    fig = certificate_ratio_figure(HCMPC(cfg.problem), points=7, state_names=cfg.state_names)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "position [m]" and ax.get_ylabel() == "velocity [m/s]"
    assert "X1 (polygon)" in {t.get_text() for t in ax.get_legend().get_texts()}
    outline = ax.patches[0].get_xy()
    assert len(outline) >= 9  # the 8 facets of X1 (closed), not its bounding box


def test_a_noisy_closed_loop_draws_the_true_and_the_measured_states():
    from pathlib import Path

    cfg = load_config(Path(__file__).resolve().parents[1] / "examples" / "mass_spring_damper.toml")
    mpc = cfg.run.controller()
    noisy = simulate(mpc, cfg.simulation.x0, 20, measurement={"std": [0.01, 0.01], "seed": 1})
    labels = lambda fig: {line.get_label() for ax in fig.axes for line in ax.get_lines()}
    drawn = labels(closed_loop_figure(noisy, cfg.problem))
    assert {"closed loop (true state)", "measured state (what the controller read)"} <= drawn
    nominal = labels(closed_loop_figure(simulate(mpc, cfg.simulation.x0, 20), cfg.problem))
    assert "closed loop" in nominal and not any(label.startswith("measured") for label in nominal)
