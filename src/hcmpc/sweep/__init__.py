"""Horizon design at scale: sweep ``(N, Ntilde)`` and initial states, recommend a pair.

:func:`sweep` evaluates every pair of a grid as ``hcmpc certify`` would (same
options, same report) plus the closed loop from each initial state (``J``,
solve-time statistics), on a local process pool by default or on an existing
Dask cluster; rows stream to a JSON-lines store as they finish, and a rerun
computes only the rows it lacks. The result is a tidy table
(:class:`SweepResult`, :meth:`SweepResult.to_dataframe`), heat maps
(:func:`plot_heatmaps`) and the cheapest pair whose certified alpha meets a
target (:func:`recommend`), checked against Proposition 5 (eq:stabhoriz).

``hcmpc.sweep`` (the attribute of the ``hcmpc`` package) is the function;
import the other names from this module: ``from hcmpc.sweep import SweepResult``.
"""

from hcmpc.sweep.api import SweepProgress, sweep
from hcmpc.sweep.dependencies import OptionalDependencyError
from hcmpc.sweep.grid import parse_horizons, x0_grid
from hcmpc.sweep.options import SweepOptions
from hcmpc.sweep.plot import plot_heatmaps
from hcmpc.sweep.recommend import Recommendation, recommend
from hcmpc.sweep.result import CertificateValue, PairSummary, SweepResult, SweepRow
from hcmpc.sweep.store import SweepStore

__all__ = [
    "CertificateValue",
    "OptionalDependencyError",
    "PairSummary",
    "Recommendation",
    "SweepOptions",
    "SweepProgress",
    "SweepResult",
    "SweepRow",
    "SweepStore",
    "parse_horizons",
    "plot_heatmaps",
    "recommend",
    "sweep",
    "x0_grid",
]
