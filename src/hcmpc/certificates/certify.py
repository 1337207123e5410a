"""One entry point for every certificate: :func:`certify`, a short orchestrator.

1. choose the evidence: a priori ``exact`` (1-D LQ), ``global`` (LQ, polyhedral
   sets, any dimension) or ``estimate`` (sampled, never certified); a
   posteriori ``trajectory`` (along the closed loop from ``x0``);
2. check the assumptions the certificates rest on where they are made
   (:mod:`~hcmpc.certificates.report.assumptions`);
3. turn the extremes into certificates, one small function per paper result
   (:mod:`~hcmpc.certificates.report.theorems`, :mod:`~hcmpc.certificates.report.assemble`);
4. evaluate the bounds at ``x0`` and check them against the simulated cost.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.certificates.evidence.estimate import estimate_extremes
from hcmpc.certificates.evidence.evidence import Evidence, Progress, over_points
from hcmpc.certificates.evidence.exact1d import exact_1d
from hcmpc.certificates.evidence.global_ import GlobalBudget, global_extremes
from hcmpc.certificates.formulas.ratios import Ratio, ratio_set
from hcmpc.settings.certify import CertifyOptions
from hcmpc.certificates.report import assumptions
from hcmpc.certificates.report.assemble import assemble, bounds_at, omega_caveats
from hcmpc.certificates.report.assumptions import loop_notes
from hcmpc.certificates.report.render import MARKERS
from hcmpc.certificates.report.report import Certificate, CertificationReport, Finding
from hcmpc.closed_loop import ClosedLoopResult, simulate
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError, InfeasibleError
from hcmpc.interrupts import Interrupted, interrupted
from hcmpc.plant import PlantSetup
from hcmpc.progress import progress_callback
from hcmpc.sets.polyhedral import Box
from hcmpc.tracking import coordinates_dict


@dataclass(frozen=True)
class PartialCertification:
    """What an interrupted a posteriori certification had computed (``Interrupted.partial``)."""

    closed_loop: ClosedLoopResult | None
    states_done: int
    states_total: int | None = None

    def describe(self) -> str:
        steps = 0 if self.closed_loop is None else self.closed_loop.steps
        if self.states_total is None:
            return f"the closed loop ({steps} steps), no certificate"
        return (f"the closed loop ({steps} steps) and {self.states_done} of "
                f"{self.states_total} pointwise decompositions, no certificate")


#: certificate names, in report order
CERTIFICATE_NAMES = (
    "alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_theorem1",
    "alpha_reduced", "alpha_theorem1_holdability", "omega_theorem2", "alpha_lcss",
)


def choose_method(mpc: HCMPC, requested: str) -> str:
    """The a priori method: ``requested``, or for ``auto`` the strongest that applies."""
    problem = mpc.problem
    lq = problem.hc().is_linear_quadratic
    one_d = problem.nx == 1 and isinstance(problem.X1, Box) and lq
    if requested == "auto":
        return "exact" if one_d else "global" if lq else "estimate"
    if requested == "exact" and not one_d:
        raise ConfigError("method", "the exact method needs a one-dimensional LQ problem with a "
                                    "box X1; use 'global' (LQ, polyhedral sets) or 'estimate'")
    if requested == "global" and not lq:
        raise ConfigError("method", "the global method needs linear dynamics, a quadratic cost "
                                    "and polyhedral sets; use 'estimate' (not a guarantee)")
    return requested


#: the ratio families only the results with decay rates read (Theorems 1-2, eq:alp_red, and
#: sigma = "auto", which chooses the rates from them)
SIGMA_FAMILIES = ("delta", "kappa", "c1", "c2", "c3", "c4")


def requested_ratios(N: int, Nt: int, opts: CertifyOptions,
                     method: str) -> tuple[dict[str, Ratio], dict[str, list[str]]]:
    """The ratios the requested certificates read, and those skipped, by the field asking for them.

    The global method bounds every ratio on its own (a partition and a branch and bound per
    group), so it computes only what the report reads: the ratios of the certificates that
    need no decay rates (eq:dyn_prog, opt_alpha, opt_omega); ``delta``, ``kappa`` and the
    sigma-free constants ``c1..c4`` only with ``sigma``; the baseline only when asked
    (:meth:`~hcmpc.settings.certify.CertifyOptions.wants_baseline`). The pointwise and exact
    methods read every ratio from the same solves, so they skip only an unwanted baseline.
    """
    baseline = opts.wants_baseline(method)
    ratios = ratio_set(N, Nt, baseline)
    skipped: dict[str, list[str]] = {}
    if not baseline and opts.baseline is None:
        skipped["baseline"] = [n for n in ratio_set(N, Nt, True) if n not in ratios]
    if method == "global" and opts.sigma is None:
        skipped["sigma"] = [n for n in ratios if n.split("[", 1)[0] in SIGMA_FAMILIES]
        ratios = {n: r for n, r in ratios.items() if n not in skipped["sigma"]}
    return ratios, skipped


def _plan(mpc: HCMPC, opts: CertifyOptions
          ) -> tuple[dict[str, Ratio], dict[str, list[str]], CertifyOptions]:
    """The ratios to compute, those skipped, and the options with ``baseline`` resolved."""
    method = choose_method(mpc, opts.method) if opts.mode == "a-priori" else "trajectory"
    ratios, skipped = requested_ratios(mpc.N, mpc.Ntilde, opts, method)
    return ratios, skipped, opts.replace(baseline=opts.wants_baseline(method))


def skipped_notes(skipped: dict[str, list[str]], ev: Evidence) -> list[str]:
    """One note per option that would compute skipped ratios, naming its flag and TOML key;
    the skipped ratios are listed in ``ev.details["skipped_ratios"]``."""
    if any(skipped.values()):
        ev.details["skipped_ratios"] = sorted(n for names in skipped.values() for n in names)
    what = {"sigma": ("delta, kappa and the constants C1-C4 of Theorems 1-2 (the ratios "
                      "delta, kappa, c1-c4)", "give decay rates"),
            "baseline": ("the baseline alpha_lcss (eq:alpha_LCSS)", "ask for it")}
    notes = []
    for name, ratios in skipped.items():
        if not ratios:
            continue
        field = CertifyOptions.field(name)
        spelling = field.flag + (f" {field.spec.metavar}" if field.spec.metavar else "")
        text, verb = what[name]
        notes.append(f"not computed (not asked for): {text}; {len(ratios)} ratios skipped "
                     f"by the global method; {verb} with {spelling} ([{field.table}] "
                     f"{field.name} in a configuration, or the keyword {field.name}=...)")
    return notes


def _a_priori(mpc: HCMPC, opts: CertifyOptions, ratios: dict, execution: ExecutionOptions | None,
              progress: Progress | None = None) -> Evidence:
    method = choose_method(mpc, opts.method)
    if method == "exact":
        return exact_1d(mpc, ratios, progress)
    if method == "global":
        budget = GlobalBudget(tolerance=opts.tolerance, time_limit=opts.time_limit,
                              split=opts.split, unit_cells=opts.unit_cells)
        return global_extremes(mpc.problem, ratios, budget, progress, execution)
    return estimate_extremes(mpc.certifying(), ratios, samples=opts.samples,
                             confidence=opts.confidence, threshold=opts.threshold, seed=opts.seed,
                             progress=progress)


def _a_posteriori(mpc: HCMPC, opts: CertifyOptions, ratios: dict, x0: np.ndarray,
                  reuse: CertificationReport | None, progress: Progress | None = None,
                  setup: PlantSetup | None = None) -> tuple[ClosedLoopResult, Evidence, list]:
    """The closed loop from ``x0`` (on ``setup``'s plant) and the pointwise evidence at the
    states its solves were given (the measured ones)."""
    if reuse is not None:
        if (reuse.mode != "a-posteriori" or reuse.evidence is None or reuse.closed_loop is None
                or (reuse.N, reuse.Ntilde) != (mpc.N, mpc.Ntilde)):
            raise ConfigError("reuse", "reuse needs an a posteriori report of the same (N, Ntilde)")
        if not np.allclose(reuse.closed_loop.states[0], x0):
            raise ConfigError("reuse", "the reused report starts from another x0")
        if setup is not None and reuse.closed_loop.conditions != setup.describe():
            raise ConfigError("reuse", f"the reused report's closed loop ran on another plant "
                                       f"({reuse.closed_loop.conditions}, not "
                                       f"{setup.describe()})")
        return reuse.closed_loop, reuse.evidence, reuse.decompositions
    try:
        loop = {} if setup is None else setup.keywords()
        run = simulate(mpc, x0, opts.n_steps, keep_solutions=True, **loop)
    except KeyboardInterrupt as err:
        stop = interrupted(err)
        raise interrupted(stop, PartialCertification(stop.partial, 0)) from None
    last = run.converged_step if run.converged_step is not None else run.steps
    states = run.measured_states[: min(last, len(run.solutions))]
    decs: list = []
    try:
        ev, _ = over_points(mpc, states, ratios, opts.threshold, method="trajectory",
                            hc_solutions=run.solutions[: len(states)], decs=decs,
                            progress=progress)
    except KeyboardInterrupt as err:
        raise interrupted(err, PartialCertification(run, len(decs), len(states))) from None
    if not run.success:
        ev.failures.insert(0, f"closed loop stopped early: {run.message}")
    return run, ev, decs


def certify(mpc: HCMPC, options: CertifyOptions | None = None, *, x0: Any = None,
            bridge: Callable | None = None, reuse: CertificationReport | None = None,
            progress: Progress | bool | None = None, execution: ExecutionOptions | None = None,
            plant: Any = None, disturbance: Any = None, measurement: Any = None,
            **changes: Any) -> CertificationReport:
    """Compute every certificate of the paper for ``mpc``'s ``(N, Ntilde)``.

    Parameters
    ----------
    mpc : HCMPC
        The controller. A priori exact/global evidence builds its own explicit
        solvers, so any converged backend works; pointwise evidence
        (trajectory, estimate) uses the controller's (auxiliary) backend.
    options : CertifyOptions, optional
        Every setting (see :class:`~hcmpc.settings.certify.CertifyOptions`).
    x0 : array_like, optional
        Bounds are reported at ``x0``; required a posteriori (the trajectory starts there).
    bridge : callable, optional
        Holding bridge for Proposition 4 (default: ``holdability.default_bridge``).
    reuse : CertificationReport, optional
        An a posteriori report of the same controller and ``x0``: its closed loop
        and decompositions are reused (e.g. with another ``discard`` or ``sigma``).
    progress : callable or bool, optional
        ``progress(message, fraction)`` as the evidence is computed (the CLI draws it;
        library code prints nothing); ``True``: a progress bar on stderr.
    execution : hcmpc.settings.ExecutionOptions, optional
        Where the global method's work units run (worker processes, a Dask
        scheduler) and their checkpoint (a resumable store; the units of other
        certifications in it are kept); the certificates do not depend on it.
    plant, disturbance, measurement : optional
        As in :func:`hcmpc.simulate`: a posteriori the closed loop runs on them (the
        ``nominal_loop`` assumption says what that certifies); a priori they are not used.
    **changes
        Option fields given as keywords (``certify(mpc, sigma=(...), x0=...)``).

    Returns
    -------
    CertificationReport

    Raises
    ------
    hcmpc.interrupts.Interrupted
        On SIGINT/SIGTERM; for the global method its ``partial`` is the report of
        the work units finished (their bounds, not proven over ``X1``).
    """
    start = time.perf_counter()
    opts = (options or CertifyOptions()).replace(**changes)
    realised = {"plant": plant, "disturbance": disturbance, "measurement": measurement}
    if progress is not None and not callable(progress):  # progress=True: a bar (hcmpc.progress)
        with progress_callback(progress, "certify", "fraction") as bar:
            return certify(mpc, opts, x0=x0, bridge=bridge, reuse=reuse, progress=bar,
                           execution=execution, **realised)
    assumptions.refuse_approximate(mpc)
    setup = PlantSetup.of(mpc.problem.dynamics, **realised)
    x0_arr, mode = _checked_x0(mpc, x0, opts.mode), opts.mode
    ratios, skipped, resolved = _plan(mpc, opts)
    solver = mpc.certifying() if mode == "a-posteriori" else mpc
    checks = {"invariance": assumptions.invariance(mpc.problem, mode),
              "x0_feasible": assumptions.x0_feasible(x0_arr, mode, _infeasibility(solver, x0_arr))}
    if checks["x0_feasible"].status == assumptions.FAILS and mode == "a-posteriori":
        return _without_closed_loop(mpc, opts, checks, x0_arr, start)
    run, ev, decs, stop = _evidence(mpc, solver, opts, ratios, x0_arr, reuse, execution,
                                    progress, setup)
    certs, constants, notes = assemble(mpc, ev, resolved, decs, bridge)
    notes += skipped_notes(skipped, ev) + loop_notes(setup, mode)
    used = mpc.certifying() if ev.method in ("trajectory", "estimate") else mpc
    if used is not mpc:
        notes.append(_AUTO_AUX_NOTE.format(aux=mpc.aux_backend, backend=mpc.backend))
    certs, loop, bounds = _at_x0(used, certs, checks, x0_arr, run, opts)
    _after_the_loop(checks, ev, loop, mode, setup)
    report = CertificationReport(
        mpc.N, mpc.Ntilde, mode, ev.method, certs, constants, bounds, ev.n_states,
        x0=x0_arr, notes=notes, findings=_findings(checks, bounds, "nominal_loop" not in checks),
        assumptions=checks, coordinates=coordinates_dict(mpc.problem),
        evidence_details={"method": ev.method, "statement": ev.statement or None, **ev.details},
        options=opts.to_dict(), elapsed=time.perf_counter() - start,
        closed_loop=run, decompositions=decs or [], evidence=ev, backends=_backends(mpc, used))
    if stop is not None:
        raise interrupted(stop, report) from None
    return report


#: the note when the closed loop and the auxiliary problems ran on the automatic aux backend
_AUTO_AUX_NOTE = ("closed loop and auxiliary problems solved by {aux!r}, chosen automatically as "
                  "the fastest backend meeting the certificates' tolerance (same optima as "
                  "{backend!r} to its tolerance); set aux_backend to choose")


def _evidence(mpc: HCMPC, solver: HCMPC, opts: CertifyOptions, ratios: dict, x0: np.ndarray | None,
              reuse: CertificationReport | None, execution: ExecutionOptions | None, progress: Any,
              setup: PlantSetup | None = None
              ) -> tuple[ClosedLoopResult | None, Evidence, list | None, Interrupted | None]:
    """The mode's evidence: ``(closed loop, evidence, decompositions, interrupt)``.

    A posteriori the closed loop from ``x0`` is run on ``solver`` (the fast certificate-grade
    backend when it was chosen automatically). An interrupted global method returns the
    evidence of the units finished and the interrupt, raised once the report is made.
    """
    if opts.mode == "a-posteriori":
        run, ev, decs = _a_posteriori(solver, opts, ratios, x0, reuse, progress, setup)
        return run, ev, decs, None
    try:
        return None, _a_priori(mpc, opts, ratios, execution, progress), None, None
    except KeyboardInterrupt as err:
        stop = interrupted(err)
        if not isinstance(stop.partial, Evidence):
            raise stop from None
        return None, stop.partial, None, stop


def _at_x0(used: HCMPC, certs: dict[str, Certificate], checks: dict, x0: np.ndarray | None,
           run: ClosedLoopResult | None, opts: CertifyOptions
           ) -> tuple[dict[str, Certificate], ClosedLoopResult | None, dict[str, Any]]:
    """The certificates under the assumptions checked, the closed loop and the bounds at ``x0``.

    A priori the closed loop from ``x0`` is simulated on ``used`` (with ``simulate``); the
    bounds are checked against it. No bound at an infeasible ``x0``.
    """
    certs = assumptions.apply(certs, checks, opts.mode)
    at = None if checks["x0_feasible"].status == assumptions.FAILS else x0
    loop = run
    if loop is None and at is not None and opts.simulate:
        loop = simulate(used, at, opts.n_steps)
    if used.problem.is_soft:  # certified only where every slack is zero
        checks["hard_constraints"] = assumptions.hard_constraints(loop, opts.mode)
        certs = assumptions.relaxation_applied(certs, checks["hard_constraints"])
    bounds = bounds_at(used, certs, at, loop)
    return omega_caveats(certs), loop, bounds


def _checked_x0(mpc: HCMPC, x0: Any, mode: str) -> np.ndarray | None:
    """``x0`` as an array: finite, of the model's size, in ``X1`` (required a posteriori)."""
    problem = mpc.problem
    if x0 is None:
        if mode == "a-posteriori":
            raise ConfigError("x0", "a posteriori certification needs x0 (the trajectory start)")
        return None
    x0_arr = np.asarray(x0, dtype=float).reshape(-1)
    if x0_arr.size != problem.nx or not np.all(np.isfinite(x0_arr)):
        raise ConfigError("x0", f"expected {problem.nx} finite entries, got {x0_arr.tolist()}")
    if not problem.X1.contains(x0_arr):
        raise ConfigError("x0", f"x0 = {x0_arr.tolist()} lies outside X1 (violation "
                          f"{problem.X1.violation(x0_arr):.3g}); the certificates assume x0 "
                          "in X1 (Assumption 2)")
    return x0_arr


def _infeasibility(solver: HCMPC, x0: np.ndarray | None) -> str:
    """The message of ``V(x0)``'s infeasibility, empty when it solves (or no ``x0``)."""
    if x0 is None:
        return ""
    try:
        solver.solve(x0)
    except InfeasibleError as err:
        return str(err)
    return ""


def _after_the_loop(checks: dict, ev: Evidence, loop: ClosedLoopResult | None, mode: str,
                    setup: PlantSetup) -> None:
    """The assumption checks that read the evidence and the closed loop, added to ``checks``."""
    checks["solver_success"] = assumptions.solver_success(
        ev.failures, mode, ev.n_states, "cells" if ev.method == "global" else "states")
    checks["J_complete"] = assumptions.J_complete(loop, mode)
    if (realised := assumptions.nominal_loop(setup, mode)) is not None:
        checks["nominal_loop"] = realised


def _findings(checks: dict, bounds: dict, nominal: bool = True) -> list[Finding]:
    out = assumptions.bound_findings(bounds, nominal)
    x0 = checks["x0_feasible"]
    if x0.status == assumptions.FAILS:
        out.insert(0, Finding("error", f"x0 is infeasible, so there is no bound at x0 ({x0.reason})"))
    return out


def _without_closed_loop(mpc: HCMPC, opts: CertifyOptions, checks: dict, x0: np.ndarray,
                         start: float) -> CertificationReport:
    """The a posteriori report when ``x0`` is infeasible: no closed loop, no certificate."""
    names = [n for n in CERTIFICATE_NAMES
             if n not in ("alpha_theorem1_holdability",)
             and (opts.wants_baseline("trajectory") or n != "alpha_lcss")]
    certs = assumptions.unavailable(names, MARKERS["x0_feasible"] + ": there is no closed loop",
                                    "trajectory")
    checks["solver_success"] = assumptions.solver_success([], "a-posteriori", 0)
    checks["J_complete"] = assumptions.J_complete(None, "a-posteriori")
    return CertificationReport(
        mpc.N, mpc.Ntilde, opts.mode, "trajectory", certs, {}, {}, 0, x0=x0,
        findings=_findings(checks, {}), assumptions=checks,
        evidence_details={"method": "trajectory", "statement": None},
        options=opts.to_dict(), elapsed=time.perf_counter() - start,
        coordinates=coordinates_dict(mpc.problem))


def _backends(mpc: HCMPC, used: HCMPC) -> dict[str, Any]:
    """What solved (``CertificationReport.backends``): the backends of ``used``, the controller
    certification ran on, and every backend whose solvers produced solutions."""
    out: dict[str, Any] = {"backend": used.backend, "aux_backend": used.aux_backend}
    if used.backend != mpc.backend:
        out["backend_requested"] = mpc.backend
    out["solved_by"] = used.solved_by()
    return out
