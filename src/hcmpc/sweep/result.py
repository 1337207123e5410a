"""Frozen results of a sweep: one :class:`SweepRow` per ``(N, Ntilde, x0)``, one :class:`SweepResult`.

A row holds the closed loop (``J``, solve-time statistics, status) and the
full certification report exactly as ``hcmpc certify --json`` prints it
(``certificate``); :meth:`SweepRow.summary` flattens it into the tidy columns
of ``hcmpc sweep --json`` (``alpha_implicit``, ``omega_implicit``, ...,
``mean_solve_ms``). :meth:`SweepResult.to_dataframe` gives the same table as a
:class:`pandas.DataFrame` (pandas is optional: ``pip install 'hcmpc[pandas]'``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from hcmpc._display import Displayed
from hcmpc.certificates.certify import CERTIFICATE_NAMES
from hcmpc.sweep.dependencies import optional

if TYPE_CHECKING:
    from hcmpc.sweep.recommend import Recommendation

#: the alphas whose certified value bounds the closed-loop cost (eq:clbd), as in the report's
#: ``bounds``; the best certified one is a pair's ``alpha``
ALPHA_NAMES = ("alpha_rdp", "alpha_implicit", "alpha_theorem1", "alpha_theorem1_holdability",
               "alpha_lcss")
#: the omegas of the lower bound (Proposition 2)
OMEGA_NAMES = ("omega_rdp", "omega_implicit", "omega_theorem2")
#: row statuses that are not a closed loop's own
SKIPPED, ERROR = "skipped", "error"


@dataclass(frozen=True)
class CertificateValue:
    """One certificate of a row: ``value``, ``status`` (certified, estimate, ...) and ``reason``."""

    value: float | None
    status: str
    reason: str | None = None


@dataclass(frozen=True, kw_only=True)
class SweepRow:
    """One evaluated (or skipped, or failed) ``(N, Ntilde, x0)``.

    Attributes
    ----------
    key : str
        Identity of the row in a store: ``(N, Ntilde, x0, mode)`` and the hash
        of the problem and settings (``spec``).
    N, Ntilde : int
    x0 : tuple of float
    mode : str
        ``a-priori``, ``a-posteriori`` or ``none`` (closed loop only).
    status : str
        The closed loop's status (``completed``, ``infeasible``, ...),
        ``skipped`` (not an HC-MPC pair) or ``error`` (``message`` says why).
    value_initial, closed_loop_cost : float or None
        ``V_N^Ntilde(x0)`` and ``J`` of the closed loop.
    solve_time_ms : mapping
        ``mean``, ``median``, ``max`` of the closed loop's solves (as ``hcmpc simulate``).
    problem_size : mapping
        ``variables`` and ``constraints`` of the pair's HC-MPC problem
        (:meth:`~hcmpc.transcription.layout.StageLayout.size`): the deterministic cost
        measure the recommendation ranks by.
    solve_time_ms_steady : mapping
        The same for a second closed loop from ``x0`` on the now warm solvers, free
        of one-time set-up costs (a fresh solver's first solves, which depend on
        what the worker computed before); the ``*_solve_ms`` columns, heat maps
        report these (the first loop's when it failed).
    step_time_ms : mapping
        ``mean``, ``median``, ``max`` wall time of a whole step (shift + solve call) of
        the same loop: what a real-time loop must fit (``*_step_ms`` columns).
    certificate : mapping or None
        The certification report (``hcmpc certify --json``'s fields).
    null_reasons : mapping
        Why a value is ``None`` (e.g. ``certificate``: the certification failed).
    elapsed_s : float
        Wall time of the row in its worker.
    worker : str
        ``host:pid`` of the worker that computed it.
    built : tuple of str
        Solvers this row had to build (the rest came from the worker's cache).
    reused : bool
        Read back from the store, not computed by this run.
    """

    key: str
    N: int
    Ntilde: int
    x0: tuple[float, ...]
    mode: str
    status: str
    message: str = ""
    spec: str = ""
    backend: str | None = None
    value_initial: float | None = None
    closed_loop_cost: float | None = None
    steps: int | None = None
    converged_step: int | None = None
    truncated: bool | None = None
    solve_time_ms: Mapping[str, float] = field(default_factory=dict)
    solve_time_ms_steady: Mapping[str, float] = field(default_factory=dict)
    step_time_ms: Mapping[str, float] = field(default_factory=dict)
    problem_size: Mapping[str, int] = field(default_factory=dict)
    constraint_violation_max: float | None = None
    raw_status: str = ""
    certificate: Mapping[str, Any] | None = None
    null_reasons: Mapping[str, str] = field(default_factory=dict)
    elapsed_s: float = 0.0
    worker: str = ""
    built: tuple[str, ...] = ()
    reused: bool = False

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], reused: bool = False) -> SweepRow:
        """A row from its JSON form (a store line); unknown keys are ignored."""
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in names}
        kwargs["x0"] = tuple(float(v) for v in data.get("x0") or ())
        kwargs["built"] = tuple(data.get("built") or ())
        kwargs["reused"] = reused
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (what a store line holds)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "reused"}
        out["x0"] = list(self.x0)
        out["built"] = list(self.built)
        for name in ("solve_time_ms", "solve_time_ms_steady", "step_time_ms", "problem_size",
                     "null_reasons"):
            out[name] = dict(getattr(self, name))
        return out

    @property
    def evaluated(self) -> bool:
        """A closed loop ran (the row is neither skipped nor an error)."""
        return self.status not in (SKIPPED, ERROR)

    @property
    def success(self) -> bool:
        return self.status == "completed"

    @property
    def certificates(self) -> dict[str, CertificateValue]:
        """Every certificate of the report (empty when none was computed)."""
        certs = (self.certificate or {}).get("certificates") or {}
        return {name: CertificateValue(c.get("value"), c.get("status", ""), c.get("reason"))
                for name, c in certs.items()}

    def _best(self, names: tuple[str, ...]) -> tuple[float | None, str | None]:
        certs = self.certificates
        found = [(c.value, n) for n in names if (c := certs.get(n)) is not None
                 and c.status == "certified" and c.value is not None]
        if not found:
            return None, None
        value, name = max(found)
        return value, name

    @property
    def alpha(self) -> float | None:
        """The largest certified alpha (each bounds ``J`` by ``V / alpha``, eq:clbd); None if none."""
        return self._best(ALPHA_NAMES)[0]

    @property
    def alpha_by(self) -> str | None:
        return self._best(ALPHA_NAMES)[1]

    @property
    def omega(self) -> float | None:
        """The largest certified omega (lower bound ``V / (1 - omega)``, with a certified alpha)."""
        return self._best(OMEGA_NAMES)[0] if self.alpha is not None else None

    @property
    def omega_by(self) -> str | None:
        return self._best(OMEGA_NAMES)[1] if self.alpha is not None else None

    @property
    def stabilizing_horizon(self) -> float | None:
        """Proposition 5's ``N - Ntilde + 1`` (eq:stabhoriz) when its constants are known."""
        return ((self.certificate or {}).get("constants") or {}).get("stabilizing_horizon")

    @property
    def sigma(self) -> tuple[float, ...] | None:
        """The decay rates ``(sigma1, ..., sigma4)`` the certificates used (given or chosen by
        ``sigma = "auto"``); ``None`` unless all four are known."""
        constants = (self.certificate or {}).get("constants") or {}
        rates = tuple(constants.get(f"sigma{i}") for i in range(1, 5))
        return None if None in rates else rates  # type: ignore[return-value]

    def _steady(self, stat: str) -> float | None:
        return (self.solve_time_ms_steady or self.solve_time_ms).get(stat) \
            if self.evaluated else None

    @property
    def mean_solve_ms(self) -> float | None:
        """Mean solve time of the warm closed loop [ms]."""
        return self._steady("mean")

    @property
    def max_solve_ms(self) -> float | None:
        """Largest solve time of the warm closed loop [ms]."""
        return self._steady("max")

    def summary(self) -> dict[str, Any]:
        """The tidy columns of one row (``hcmpc sweep --json``'s ``pairs`` entries)."""
        out: dict[str, Any] = {"N": self.N, "Ntilde": self.Ntilde, "x0": list(self.x0),
                               "mode": self.mode, "status": self.status,
                               "message": self.message or None}
        certs = self.certificates
        for name in CERTIFICATE_NAMES:
            cert = certs.get(name)
            out[name] = None if cert is None else cert.value
        for name in CERTIFICATE_NAMES:
            cert = certs.get(name)
            out[f"{name}_status"] = None if cert is None else cert.status
        out.update(
            alpha=self.alpha, alpha_by=self.alpha_by, omega=self.omega, omega_by=self.omega_by,
            stabilizing_horizon=self.stabilizing_horizon, method=(self.certificate or {}).get(
                "method"), sigma=None if self.sigma is None else list(self.sigma),
            value_initial=self.value_initial, closed_loop_cost=self.closed_loop_cost,
            steps=self.steps, raw_status=self.raw_status or None,
            mean_solve_ms=self.mean_solve_ms, median_solve_ms=self._steady("median"),
            max_solve_ms=self.max_solve_ms, mean_step_ms=self.step_time_ms.get("mean"),
            max_step_ms=self.step_time_ms.get("max"),
            elapsed_s=self.elapsed_s, key=self.key, reused=self.reused,
        )
        if self.null_reasons:
            out["null_reasons"] = dict(self.null_reasons)
        return out


@dataclass(frozen=True)
class PairSummary:
    """One ``(N, Ntilde)`` over all its initial states (what the heat maps and recommendation read).

    ``alpha``/``omega`` are the smallest over the states (``None`` unless every
    state has a certified one); solve times are the mean of the means and the
    largest maximum; ``stabilizing_horizon`` the largest known; ``problem_size``
    ``(variables, constraints)`` of the pair's problem (``None`` for rows stored
    without it).
    """

    N: int
    Ntilde: int
    rows: tuple[SweepRow, ...]
    alpha: float | None
    alpha_by: str | None
    omega: float | None
    mean_solve_ms: float | None
    max_solve_ms: float | None
    stabilizing_horizon: float | None
    all_completed: bool
    problem_size: tuple[int, int] | None = None


def summarize_pairs(rows: tuple[SweepRow, ...] | list[SweepRow]) -> list[PairSummary]:
    """Group evaluated rows by ``(N, Ntilde)`` (first-seen order)."""
    groups: dict[tuple[int, int], list[SweepRow]] = {}
    for row in rows:
        if row.status != SKIPPED:
            groups.setdefault((row.N, row.Ntilde), []).append(row)
    out = []
    for (N, Nt), group in groups.items():
        alphas = [r.alpha for r in group]
        omegas = [r.omega for r in group]
        means = [r.mean_solve_ms for r in group if r.mean_solve_ms is not None]
        maxes = [r.max_solve_ms for r in group if r.max_solve_ms is not None]
        stab = [r.stabilizing_horizon for r in group if r.stabilizing_horizon is not None]
        sizes = {(int(r.problem_size["variables"]), int(r.problem_size["constraints"]))
                 for r in group if r.problem_size}
        alpha = min(alphas) if alphas and None not in alphas else None  # type: ignore[type-var]
        by = min(group, key=lambda r: r.alpha or 0.0).alpha_by if alpha is not None else None
        out.append(PairSummary(
            N, Nt, tuple(group), alpha, by,
            min(omegas) if omegas and None not in omegas else None,  # type: ignore[type-var]
            sum(means) / len(means) if len(means) == len(group) else None,
            max(maxes) if maxes else None, max(stab) if stab else None,
            all(r.success for r in group), max(sizes) if sizes else None))
    return out


@dataclass(frozen=True, kw_only=True)
class SweepResult(Displayed):
    """Every row of a sweep (grid order: ``N``, then ``Ntilde``, then ``x0``) and the answer.

    Attributes
    ----------
    rows : tuple of SweepRow
    recommendation : Recommendation
        The cheapest pair meeting ``target_alpha`` (:mod:`hcmpc.sweep.recommend`).
    N, Ntilde : tuple of int
        The grid.
    x0s : tuple of tuple of float
    mode : str
    spec : str
        Hash of the problem and settings (the rows' ``spec``).
    source : str
        The configuration (path) or ``"<problem>"``.
    computed, reused, skipped, failed : int
        Rows computed by this run, read back from the store, not HC-MPC pairs,
        and errors.
    executor : str
        ``serial``, ``process`` or ``dask``.
    workers : int
        Worker processes (local pools; 1 for serial; the cluster's workers for Dask).
    elapsed_s : float
    store : str or None
        The JSON-lines file rows were streamed to.
    partial : bool
        Interrupted: rows are missing (``interrupted_by`` names the signal).
    """

    rows: tuple[SweepRow, ...]
    recommendation: Recommendation
    N: tuple[int, ...]
    Ntilde: tuple[int, ...]
    x0s: tuple[tuple[float, ...], ...]
    mode: str
    spec: str
    source: str
    computed: int
    reused: int
    skipped: int
    failed: int
    executor: str
    workers: int
    elapsed_s: float
    target_alpha: float | None = None
    store: str | None = None
    partial: bool = False
    interrupted_by: str | None = None

    @property
    def total(self) -> int:
        """Rows of the full grid (``len(N) * len(Ntilde) * len(x0s)``)."""
        return len(self.N) * len(self.Ntilde) * len(self.x0s)

    def summary(self, with_certificates: bool | None = None) -> str:
        """The readable table and the recommendation (``print(result)``; :mod:`.display`)."""
        from hcmpc.sweep import display

        return display.summary(self, with_certificates)

    def _table(self) -> tuple[str, list[str], list[list[str]]]:
        from hcmpc.sweep import display

        head, rows = display.table(self, any(r.certificate for r in self.rows))
        return display.recommendation_line(self), head, rows

    def pairs(self) -> list[dict[str, Any]]:
        """The tidy table: :meth:`SweepRow.summary` of every row."""
        return [row.summary() for row in self.rows]

    def by_pair(self) -> list[PairSummary]:
        return summarize_pairs(self.rows)

    def row(self, N: int, Ntilde: int, x0: Any = None) -> SweepRow:
        """The row of ``(N, Ntilde)`` (at ``x0``; the first state when omitted)."""
        for r in self.rows:
            if (r.N, r.Ntilde) == (N, Ntilde) and (x0 is None or tuple(
                    float(v) for v in (x0 if hasattr(x0, "__len__") else [x0])) == r.x0):
                return r
        raise KeyError((N, Ntilde, x0))

    def to_dict(self, full: bool = False) -> dict[str, Any]:
        """``pairs`` and ``recommendation`` (and the full ``rows`` with ``full=True``)."""
        out: dict[str, Any] = {
            "source": self.source, "mode": self.mode, "spec": self.spec, "N": list(self.N),
            "Ntilde": list(self.Ntilde), "x0s": [list(x) for x in self.x0s],
            "target_alpha": self.target_alpha, "executor": self.executor,
            "workers": self.workers, "total": self.total, "computed": self.computed,
            "reused": self.reused, "skipped": self.skipped, "failed": self.failed,
            "elapsed_s": self.elapsed_s, "store": self.store, "partial": self.partial,
            "interrupted_by": self.interrupted_by, "pairs": self.pairs(),
            "recommendation": self.recommendation.to_dict(),
        }
        if full:
            out["rows"] = [r.to_dict() for r in self.rows]
        return out

    def to_dataframe(self) -> Any:
        """The tidy table as a :class:`pandas.DataFrame` (one row per ``(N, Ntilde, x0)``).

        Raises
        ------
        OptionalDependencyError
            pandas is not installed (``pip install 'hcmpc[pandas]'``).
        """
        pandas = optional("pandas", "pandas", "SweepResult.to_dataframe")
        table = self.pairs()
        for entry in table:
            entry.pop("null_reasons", None)
            entry["x0"] = tuple(entry["x0"])
        return pandas.DataFrame(table)
