"""Heat maps of a sweep over ``(N, Ntilde)``: certified alpha, omega, mean and max solve time.

Cells without a value (pairs outside the HC-MPC family, failed rows, no
certified alpha) are light grey; the recommended pair is framed in red; a legend
says both. In-cell numbers grow with the cells (at least :data:`MIN_FONT` pt). Solve
times are those of the warm closed loop (:attr:`~hcmpc.sweep.result.SweepRow.solve_time_ms_steady`). The PNG is
written atomically (:func:`hcmpc._io.atomic_path`): whole or not at all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hcmpc._io import atomic_path
from hcmpc.sweep.result import SweepResult

#: the four panels: attribute of PairSummary, title
PANELS = (("alpha", "certified alpha (larger is better)"),
          ("omega", "certified omega"),
          ("mean_solve_ms", "mean solve time, warm [ms]"),
          ("max_solve_ms", "max solve time, warm [ms]"))
#: cells annotated with their value up to this grid size
ANNOTATE_UP_TO = 200
#: font size of the in-cell numbers: at least this, larger for small grids
MIN_FONT = 9
#: colour of cells without a value
NO_VALUE = "#d9d9d9"


def heatmap_arrays(result: SweepResult) -> dict[str, np.ndarray]:
    """One ``len(N) x len(Ntilde)`` array per panel (NaN where there is no value)."""
    rows_of = {n: i for i, n in enumerate(result.N)}
    cols_of = {n: j for j, n in enumerate(result.Ntilde)}
    out = {name: np.full((len(result.N), len(result.Ntilde)), np.nan) for name, _ in PANELS}
    for pair in result.by_pair():
        i, j = rows_of.get(pair.N), cols_of.get(pair.Ntilde)
        if i is None or j is None:
            continue
        for name, _ in PANELS:
            value = getattr(pair, name)
            if value is not None:
                out[name][i, j] = float(value)
    return out


def plot_heatmaps(result: SweepResult, path: str | Path, title: str | None = None) -> Path:
    """Write the four heat maps of ``result`` to the PNG ``path`` (atomically).

    Parameters
    ----------
    result : SweepResult
    path : str or Path
        The PNG file (folders are created).
    title : str, optional
        Figure title (default: the source and mode).

    Returns
    -------
    Path
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    arrays = heatmap_arrays(result)
    nN, nT = len(result.N), len(result.Ntilde)
    width = min(6.0 + 0.45 * nT, 18.0)
    fig = Figure(figsize=(2 * width, 2 * min(3.0 + 0.3 * nN, 9.0)), layout="constrained")
    axes = fig.subplots(2, 2)
    rec = result.recommendation
    for ax, (name, label) in zip(axes.flat, PANELS):
        data = np.ma.masked_invalid(arrays[name])
        image = ax.imshow(data, origin="lower", aspect="auto", cmap=_cmap(name),
                          interpolation="nearest")
        fig.colorbar(image, ax=ax)
        ax.set_title(label)
        ax.set_xlabel("Ntilde")
        ax.set_ylabel("N")
        ax.set_xticks(range(nT), [str(v) for v in result.Ntilde])
        ax.set_yticks(range(nN), [str(v) for v in result.N])
        if nN * nT <= ANNOTATE_UP_TO:
            _annotate(ax, arrays[name], max(MIN_FONT, min(14, 90 // max(nN, nT))))
        if rec.N is not None and rec.N in result.N and rec.Ntilde in result.Ntilde:
            ax.add_patch(Rectangle((result.Ntilde.index(rec.Ntilde) - 0.5,
                                    result.N.index(rec.N) - 0.5), 1, 1, fill=False,
                                   edgecolor="red", linewidth=2.5, zorder=3))
    target = f", target alpha {rec.target_alpha:g}" if rec.target_alpha is not None else ""
    chosen = (f"recommended (N, Ntilde) = ({rec.N}, {rec.Ntilde}) (red frame)" if rec.N is not None
              else "no pair recommended")
    fig.suptitle(title or f"{result.source}: {result.mode}{target}; {chosen}")
    fig.legend(handles=[Patch(facecolor=NO_VALUE, edgecolor="0.5",
                              label="no value (outside the HC-MPC family, failed, or no "
                                    "certified alpha / omega)"),
                        Patch(facecolor="none", edgecolor="red", linewidth=2.5,
                              label="recommended pair")],
               loc="outside lower center", ncols=2)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    return path


def _cmap(name: str) -> Any:
    import matplotlib

    cmap = matplotlib.colormaps["viridis" if name.startswith(("alpha", "omega")) else "magma_r"]
    return cmap.with_extremes(bad=NO_VALUE)


def _annotate(ax: Any, values: np.ndarray, fontsize: int = MIN_FONT) -> None:
    for (i, j), v in np.ndenumerate(values):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=fontsize, color="black",
                    bbox={"facecolor": "white", "alpha": 0.6, "linewidth": 0, "pad": 0.5})
