"""The assumptions certificates rest on, checked where the certificate is made.

Every report carries one :class:`AssumptionCheck` per assumption, each
``holds``, ``fails`` or ``not checked``, with its witness, what the status
does to the certificates (``effect``) and what to do about a failure (``fix``):

``invariance``
    Assumption 2 (``X1`` control invariant under ``U``), decided exactly for
    linear dynamics and polyhedral ``X1``
    (:func:`hcmpc.checks.check_control_invariance`). A priori, a failure makes
    every certificate not certified; a posteriori the certificates hold along
    the closed loop they were read from (the paper's Section VI-B setting).
``x0_feasible``
    ``V_N^Ntilde(x0)`` exists: without it there is no bound at ``x0`` and no
    closed loop (an error-level finding).
``solver_success``
    every auxiliary solve succeeded: a certificate that reads a failed one is
    not applicable (:func:`hcmpc.certificates.report.theorems.side`).
``J_complete``
    the closed-loop cost ``J`` reached the equilibrium; a truncated ``J`` is a
    lower estimate of the infinite-horizon cost, so only the upper bound can
    be violated by it (:func:`bound_findings`).
``hard_constraints``
    only for a problem with a soft set (:mod:`hcmpc.sets.soft`): no slack was
    positive along the closed loop, so every solve was the hard problem's and the
    paper's results apply; otherwise (or when no closed loop was run) every
    certificate is not certified (:func:`hard_constraints`).
``nominal_loop``
    (a posteriori, only when it fails) the closed loop simulated a plant other
    than the model, a disturbance or measurement noise (:mod:`hcmpc.plant`):
    the paper's results assume the nominal loop.

Approximate (real-time iteration) backends are refused before any of this.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc.certificates.report.render import MARKERS
from hcmpc.certificates.report.report import NOT_APPLICABLE, Certificate, Finding
from hcmpc.checks import check_control_invariance
from hcmpc.closed_loop import ClosedLoopResult
from hcmpc.controller import HCMPC, solver_key
from hcmpc.exceptions import ConfigError
from hcmpc.plant import PlantSetup
from hcmpc.problem import HCMPCProblem
from hcmpc.backends import backends_with, capabilities

#: relative tolerance of the closed-loop bound check
BOUND_TOL = 1e-7

#: the three outcomes of an assumption check
HOLDS, FAILS, NOT_CHECKED = "holds", "fails", "not checked"

#: what each assumption states, in report order
STATEMENTS = {
    "invariance": "Assumption 2: X1 is control invariant under U",
    "x0_feasible": "x0 is feasible: V_N^Ntilde(x0) exists",
    "solver_success": "every auxiliary solve succeeded",
    "J_complete": "J is the infinite-horizon closed-loop cost (the closed loop reached the "
                  "equilibrium)",
    "hard_constraints": "no constraint was relaxed: every slack of a soft set is zero",
    "nominal_loop": "the closed loop is the nominal one: plant = model, no disturbance, exact "
                    "measurement",
}

#: what a failed (or unchecked) assumption does to the certificates; docs/certificates.md
#: states the same (tests/certificates/test_assumptions.py compares them)
EFFECTS = {
    ("invariance", FAILS, "a-priori"): "every a priori certificate is not certified",
    ("invariance", FAILS, "a-posteriori"):
        "the certificates keep their status: they hold along this closed loop, which stayed "
        "feasible, for this x0 only; a priori (uniformly over X1) they would not be certified",
    ("invariance", NOT_CHECKED, "a-priori"):
        "the certificates rest on it unchecked: make sure X1 is control invariant",
    ("invariance", NOT_CHECKED, "a-posteriori"):
        "the certificates hold along this closed loop, for this x0 only",
    ("x0_feasible", FAILS, "a-priori"):
        "no bound at x0: the certificates (uniform over X1) are reported, but V(x0) and the "
        "bounds are not; an error-level finding",
    ("x0_feasible", FAILS, "a-posteriori"):
        "there is no closed loop: every certificate is not applicable; an error-level finding",
    ("nominal_loop", FAILS, "a-posteriori"):
        "the certificates are the model's, at the states the controller was given along the "
        "realised trajectory; they say nothing about the plant, and the bounds at x0 do not "
        "bound the realised J (compared with them as a warning only)",
}
#: effects that are the same in both modes
EFFECTS.update({(name, FAILS, mode): effect for name, effect in {
    "solver_success": "every certificate that reads a failed solve is not applicable",
    "J_complete": "J is a truncated sum, a lower estimate of the infinite-horizon cost: it is "
                  "checked against the upper bound only (J below the lower bound is not a "
                  "violation)",
    "hard_constraints": "every certificate is not certified: the theory is the hard "
                        "problem's, and a relaxed constraint leaves it",
}.items() for mode in ("a-priori", "a-posteriori")})
EFFECTS.update({("hard_constraints", NOT_CHECKED, mode): "every certificate is not certified: "
                "without a closed loop no slack was read" for mode in ("a-priori", "a-posteriori")})

#: the two ways to replace a non-invariant X1 by its maximal control invariant subset
INVARIANCE_FIX = (
    "compute X1's maximal control invariant subset: hcmpc invariant CONFIG --within X1 "
    "--out X1.toml (paste the printed [sets.X1] table); or in the config rename [sets.X1] to "
    "[sets.X] and add\n"
    '[sets.X1]\nkind = "invariant"\nwithin = "X"'
)


@dataclass(frozen=True)
class AssumptionCheck:
    """One assumption of a report: ``holds``, ``fails`` or ``not checked``.

    Attributes
    ----------
    name : str
        ``invariance``, ``x0_feasible``, ``solver_success`` or ``J_complete``.
    status : str
        :data:`HOLDS`, :data:`FAILS` or :data:`NOT_CHECKED`.
    reason : str
        What was found (a failure's witness in words), or why it was not checked.
    witness : list of float or None
        The state that breaks it.
    effect : str
        What this status does to the certificates (empty when it holds).
    fix : str
        What to do about a failure (empty when there is nothing to suggest).
    details : dict
        The check's own fields (for invariance: ``invariant``, ``method``,
        ``margin``, ``vertices``).
    """

    name: str
    status: str
    reason: str
    witness: list[float] | None = None
    effect: str = ""
    fix: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def statement(self) -> str:
        return STATEMENTS[self.name]

    def to_dict(self) -> dict[str, Any]:
        return {"statement": self.statement, "status": self.status, "reason": self.reason,
                "witness": self.witness, "effect": self.effect or None, "fix": self.fix or None,
                **self.details}

    def __getitem__(self, key: str) -> Any:
        """A field of the JSON form (``check["status"]``, ``check["invariant"]``)."""
        return self.to_dict()[key]


def _check(name: str, status: str, mode: str, reason: str, witness: Any = None,
           fix: str = "", **details: Any) -> AssumptionCheck:
    w = None if witness is None else np.round(np.asarray(witness, float), 12).tolist()
    effect = EFFECTS.get((name, status, mode), "")
    return AssumptionCheck(name, status, reason, w, effect, fix if status == FAILS else "",
                           details)


def refuse_approximate(mpc: HCMPC, auxiliary: bool = True) -> None:
    """Certificates take differences of converged value functions: refuse approximate solvers.

    Decided from the backends' declared capabilities
    (:func:`~hcmpc.backends.capabilities`, nothing is imported), so a main solver the
    certificate never calls is not built for the check.
    """
    names = [("backend", mpc.backend, mpc.N, mpc.Ntilde)]
    if auxiliary:
        names.append(("aux_backend", mpc.aux_backend, mpc.Ntilde, mpc.Ntilde))
    for label, name, N, Ntilde in names:
        built = mpc.cache.peek(solver_key(name, "hc", N, Ntilde))  # given or built before
        if not capabilities(name).converged or getattr(built, "is_approximate", False):
            qp = ", ".join(backends_with(converged=True, linear_only=True))
            nlp = ", ".join(backends_with(converged=True, linear_only=False))
            raise ConfigError(label, f"certificates take differences of converged value "
                              f"functions; backend {name!r} returns approximate "
                              f"iterates. Use a converged backend ({qp} for QPs; {nlp} for "
                              "NLPs)")


def invariance(problem: HCMPCProblem, mode: str = "a-priori") -> AssumptionCheck:
    """Assumption 2, decided where it can be (linear dynamics, polyhedral ``X1``).

    The fix names the config as ``CONFIG`` (the CLI puts in the path).
    """
    check = check_control_invariance(problem)
    status = {True: HOLDS, False: FAILS, None: NOT_CHECKED}[check.invariant]
    raw = check.to_dict()
    return _check("invariance", status, mode, check.reason, check.witness, INVARIANCE_FIX,
                  **{k: raw[k] for k in ("invariant", "method", "margin", "vertices")})


def x0_feasible(x0: np.ndarray | None, mode: str, failure: str = "") -> AssumptionCheck:
    """Feasibility of ``x0`` (``failure``: the infeasibility message, empty when it solved)."""
    if x0 is None:
        return _check("x0_feasible", NOT_CHECKED, mode, "no x0 given (bounds are uniform over X1)")
    if failure:
        return _check("x0_feasible", FAILS, mode, failure, x0,
                      "choose an x0 from which the constraints can be met (inside the control "
                      "invariant subset of X1: see the invariance fix)")
    return _check("x0_feasible", HOLDS, mode, "V_N^Ntilde(x0) was solved")


def solver_success(failures: list[str], mode: str, examined: int,
                   unit: str = "states") -> AssumptionCheck:
    """Whether every auxiliary solve of the evidence succeeded (``examined`` ``unit``)."""
    if not failures and not examined:
        return _check("solver_success", NOT_CHECKED, mode, "no auxiliary problem was solved")
    if not failures:
        return _check("solver_success", HOLDS, mode,
                      f"no failed solve at the {examined} {unit} examined")
    return _check("solver_success", FAILS, mode,
                  f"{len(failures)} solves failed, e.g. {failures[0]}",
                  fix="an infeasible auxiliary problem usually means X1 is not control "
                      "invariant (see invariance); otherwise try another aux_backend")


def J_complete(run: ClosedLoopResult | None, mode: str) -> AssumptionCheck:
    """Whether the closed-loop cost ``J`` is complete or a truncated (lower) estimate."""
    if run is None:
        return _check("J_complete", NOT_CHECKED, mode, "no closed loop was simulated")
    if not run.success:
        return _check("J_complete", NOT_CHECKED, mode,
                      f"the closed loop stopped early ({run.status}): no J")
    if run.truncated:
        return _check("J_complete", FAILS, mode,
                      f"the closed loop did not reach ||x|| <= {run.tol:g} within {run.steps} "
                      f"steps (||x_K|| = {run.residual_norm:.3g}): J sums {run.steps} stage "
                      "costs only", fix="simulate more steps (--steps, [simulation] steps)")
    return _check("J_complete", HOLDS, mode,
                  f"||x|| <= {run.tol:g} after {run.converged_step} steps")


def hard_constraints(run: ClosedLoopResult | None, mode: str) -> AssumptionCheck:
    """Whether the closed loop of a problem with a soft set relaxed no constraint."""
    if run is None:
        return _check("hard_constraints", NOT_CHECKED, mode, "no closed loop was simulated, so "
                      "no slack was read (simulate = true runs one)")
    if run.slack_max > 0.0:
        step = int(np.argmax(run.slacks))
        return _check("hard_constraints", FAILS, mode,
                      f"{MARKERS['hard_constraints']} (slack {run.slack_max:.3g} at step {step})",
                      run.states[step], fix="start inside the control invariant X1, or make the "
                      "set hard to have the solver stop where it is infeasible")
    return _check("hard_constraints", HOLDS, mode, f"every slack is zero over the {run.steps} "
                  "closed-loop steps")


def relaxation_applied(certs: dict[str, Certificate],
                       check: AssumptionCheck) -> dict[str, Certificate]:
    """Every certificate not certified unless ``check`` (:func:`hard_constraints`) holds."""
    if check.status == HOLDS:
        return certs
    reason = check.reason if check.status == FAILS else \
        f"the slacks of the soft sets were not checked ({check.reason})"
    return {name: c.uncertified(reason) for name, c in certs.items()}


def apply(certs: dict[str, Certificate], checks: dict[str, AssumptionCheck],
          mode: str) -> dict[str, Certificate]:
    """Give each certificate the status its failed assumptions imply (:data:`EFFECTS`)."""
    inv = checks.get("invariance")
    if mode == "a-priori" and inv is not None and inv.status == FAILS:
        where = "" if inv.witness is None else f" (witness x = {inv.witness})"
        reason = MARKERS["invariance"] + where
        certs = {name: c.uncertified(reason) for name, c in certs.items()}
    return certs


def unavailable(names: list[str], reason: str, method: str) -> dict[str, Certificate]:
    """Certificates that could not be computed at all (e.g. no closed loop from x0)."""
    return {n: Certificate(n, None, NOT_APPLICABLE, reason, method=method) for n in names}


def bound_findings(bounds: dict[str, Any], nominal: bool = True) -> list[Finding]:
    """``lower <= J <= upper`` for a simulated closed-loop cost ``J`` (certified bounds only).

    A truncated ``J`` is a lower estimate of the infinite-horizon cost: it is
    compared with the upper bound only. The ``J`` of a loop that is not ``nominal``
    (a plant, a disturbance, noise) is not what the bounds are about: outside them
    is a warning, not a wrong certificate.
    """
    J = bounds.get("closed_loop_cost")
    if J is None or not np.isfinite(J):
        return []
    out = []
    upper, lower = bounds.get("upper"), bounds.get("lower")
    scale = BOUND_TOL * (1.0 + abs(J))
    if upper is not None and J > upper + scale:
        which = ", ".join(f"{k} = {v:.10g}" for k, v in bounds.get("upper_by", {}).items()
                          if J > v + scale)
        out.append(Finding("error", f"the simulated closed-loop cost J = {J:.10g} exceeds the "
                           f"certified upper bound ({which}): a certificate is wrong"))
    truncated = bool(bounds.get("closed_loop_truncated"))
    if lower is not None and not truncated and J < lower - scale:
        which = ", ".join(f"{k} = {v:.10g}" for k, v in bounds.get("lower_by", {}).items()
                          if J < v - scale)
        out.append(Finding("error", f"the simulated closed-loop cost J = {J:.10g} is below the "
                           f"certified lower bound ({which}): a certificate is wrong"))
    if not nominal:
        return [Finding("warning", f.message.replace("simulated closed-loop cost", "realised "
                        "closed-loop cost").replace("a certificate is wrong", "the loop is not "
                        "the nominal one the bounds are about (no certificate is wrong)"))
                for f in out]
    return out


#: what a posteriori certificates of a loop that is not the nominal one certify
REALISED_NOTE = (
    "a posteriori on a loop that is not the nominal one ({loop}): the certificates bound the "
    "model's value V_N^Ntilde and the model's stage costs at the states the controller was "
    "given along the realised trajectory (the measured states); they certify nothing about the "
    "plant. The paper's results (V/alpha >= J >= V/(1-omega), Theorems 1-2) assume the nominal "
    "loop: plant = model, no disturbance, exact measurement; the closed-loop cost J checked "
    "against the bounds is the realised one, of the true states, which those results do not "
    "bound")
#: the same for a priori certificates given a plant (they ignore it)
NOMINAL_NOTE = ("a priori the certificates and the closed loop they are checked against are "
                "the nominal loop's (plant = model, no disturbance, exact measurement); the "
                "given plant ({loop}) is not used: run hcmpc simulate, or --mode a-posteriori, "
                "for the realised loop")


def nominal_loop(setup: PlantSetup, mode: str) -> AssumptionCheck | None:
    """The ``nominal_loop`` check of an a posteriori report on another loop (else ``None``)."""
    if setup.nominal or mode != "a-posteriori":
        return None
    return _check("nominal_loop", FAILS, mode, f"the loop was not the model's: {setup.describe()}",
                  fix="certify the nominal loop (no [plant], [disturbance], [measurement]) for "
                      "the paper's bounds; hcmpc simulate reports the realised loop's "
                      "violations")


def loop_notes(setup: PlantSetup, mode: str) -> list[str]:
    """The note that says what certificates of a non-nominal loop certify (none if nominal)."""
    if setup.nominal:
        return []
    text = REALISED_NOTE if mode == "a-posteriori" else NOMINAL_NOTE
    return [text.format(loop=setup.describe())]
