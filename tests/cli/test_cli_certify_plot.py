"""``hcmpc certify --mode a-posteriori --plot``: the trajectory's alphas, never the a priori map."""

from __future__ import annotations

from pathlib import Path

import pytest

import hcmpc.plots
from hcmpc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = ROOT / "examples" / "pendulum" / "pendulum.toml"


@pytest.fixture(autouse=True)
def private(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list:
    """The reports the trajectory figure drew; the a priori map must not be drawn at all."""
    def no_map(*args, **kwargs):
        raise AssertionError("the a priori map over X1 was drawn for an a posteriori report")

    seen: list = []
    real = hcmpc.plots.certificate_trajectory_figure

    def spy(report, *args, **kwargs):
        seen.append(report)
        return real(report, *args, **kwargs)

    monkeypatch.setattr(hcmpc.plots, "certificate_ratio_figure", no_map)
    monkeypatch.setattr(hcmpc.plots, "certificate_trajectory_figure", spy)
    return seen


@pytest.mark.parametrize("config", ["mass-spring-damper", str(PENDULUM)],
                         ids=["invariant-X1", "non-invariant-X1"])
def test_a_posteriori_plot_draws_the_trajectory_and_exits_0(config, drawn, tmp_path, capsys):
    code = main(["certify", config, "--mode", "a-posteriori", "--plot", "f.png"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "no figure written" not in err and "figure written to f.png" in err
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (report,) = drawn
    assert report.mode == "a-posteriori" and report.decompositions
    fig = hcmpc.plots.certificate_trajectory_figure(report)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "closed-loop step k"
    labels = [line.get_label() for line in ax.get_lines()]
    assert any(label.startswith("alpha_rdp(x_k)") for label in labels)
    rdp = report.certificates["alpha_rdp"]
    assert rdp.status == "certified"
    assert f"alpha_rdp = {rdp.value:.6g} (certified)" in labels  # the bound J <= V/alpha uses
    points = next(line for line in ax.get_lines() if line.get_label().startswith("alpha_rdp("))
    assert min(v for v in points.get_ydata() if v == v) == pytest.approx(rdp.value, rel=1e-6)


def test_the_a_priori_figure_is_refused_in_3d_but_not_the_trajectory(capsys) -> None:
    assert main(["certify", "quadrotor", "--mode", "a-priori", "--no-baseline", "--plot",
                 "q.png"]) == 2  # refused before certifying
    assert "--mode a-posteriori draws the alphas along the closed loop in any dimension" in \
        capsys.readouterr().err
