"""``--plot FILE`` of ``simulate``, ``certify`` and ``bench`` (figures of :mod:`hcmpc.plots`).

Each writes the figure atomically and prints one line saying where; a figure
that cannot be drawn or written is one error line after the result (which is
printed first, so nothing computed is lost), and the command exits 1.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from hcmpc.exceptions import HCMPCError


def _write(path: str | Path, make: Any) -> int:
    """Draw with ``make()`` and save to ``path``; 0, or 1 after an error line."""
    from hcmpc.plots import save_figure

    try:
        fig = make()
        where = save_figure(fig, path)
    except HCMPCError as err:
        print(f"hcmpc: error: {' '.join(str(err).split())}; no figure written", file=sys.stderr)
        return 1
    except OSError as err:
        print(f"hcmpc: error: cannot write the figure {str(path)!r}: {err.strerror or err}; "
              "the result was printed above", file=sys.stderr)
        return 1
    print(f"hcmpc: figure written to {where}", file=sys.stderr)
    return 0


def plot_closed_loop(path: str | Path, cfg: Any, controller: Any, result: Any) -> int:
    """States, inputs, ``X1``/``X2`` bands, the prediction at ``x0`` and where its tail starts."""
    from hcmpc.plots import closed_loop_figure

    from hcmpc.tracking import coordinates_of

    coords = coordinates_of(cfg.problem)  # a [target] or [cost] S config: drawn in true coordinates

    def make() -> Any:
        prediction = None
        try:
            sol = controller.solve(result.states[0] if coords is None else cfg.simulation.x0)
            prediction = sol if sol.success else None
        except HCMPCError:
            prediction = None
        if coords is not None and prediction is not None:
            prediction = coords.true_solution(prediction)
        return closed_loop_figure(result, cfg.problem if coords is None else coords.model,
                                  prediction,
                                  title=f"{cfg.ocp.name}, backend {controller.backend}",
                                  state_names=cfg.state_names, input_names=cfg.input_names)

    return _write(path, make)


def plot_certificate(path: str | Path, mpc: Any, report: Any, state_names: Any = None) -> int:
    """The figure of the report's evidence.

    A priori: the implicit alpha of Lemma 3 over ``X1`` (1-D/2-D) with the worst
    state marked. A posteriori: the pointwise alphas along the closed loop the
    certificate was read from, with the certified ones (any dimension; nothing is
    solved outside that trajectory).
    """
    from hcmpc.plots import certificate_ratio_figure, certificate_trajectory_figure

    if report.mode == "a-posteriori":
        return _write(path, lambda: certificate_trajectory_figure(report))
    return _write(path, lambda: certificate_ratio_figure(mpc, report, state_names=state_names))


def plot_bench(path: str | Path, result: dict[str, Any]) -> int:
    """Median and max step time per method and variant."""
    from hcmpc.plots import bench_figure

    return _write(path, lambda: bench_figure(result))
