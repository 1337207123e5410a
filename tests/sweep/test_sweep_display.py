"""``print(result)`` and the notebook table of a sweep (hcmpc.sweep.display)."""

from __future__ import annotations

from hcmpc.sweep import sweep


def test_sweep_result_prints_its_table_and_shows_as_html():
    result = sweep("scalar", N=[5, 6], Ntilde=[3], workers=1)
    text = str(result)
    lines = text.splitlines()
    assert text == result.summary() and lines[0].startswith("sweep of ")
    assert "4 of" not in lines[0] and "2 of 2 rows" in lines[0]
    assert any(ln.split()[:2] == ["5", "3"] for ln in lines)
    assert lines[-1].startswith("recommendation: ")
    html = result._repr_html_()
    assert html.startswith("<table>") and "<th>Ntilde</th>" in html and "<th>alpha</th>" in html
    assert html.count("<tr>") == 3  # the header and the two pairs


def test_heat_maps_have_a_legend_and_readable_numbers(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from hcmpc.sweep.plot import MIN_FONT, plot_heatmaps

    figures = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (figures.append(self),
                                                                   save(self, *a, **k)))
    result = sweep("scalar", N=[4, 5], Ntilde=[2, 3], workers=1)
    plot_heatmaps(result, tmp_path / "maps.png")
    (fig,) = figures
    legend = {t.get_text() for t in fig.legends[0].get_texts()}
    assert "recommended pair" in legend and any(t.startswith("no value") for t in legend)
    sizes = [t.get_fontsize() for ax in fig.axes for t in ax.texts]
    assert sizes and min(sizes) >= MIN_FONT
