"""The global a priori certificates against an independent dense search (issue 9).

For random 2-D and 3-D linear instances (box and polytope ``X1``, control invariant,
``N <= 6``), ``certify(..., method global)`` is compared with ratios evaluated by
:mod:`independent` (stage-wise QPs solved by qpOASES, no hcmpc solver code) on a grid
of ``X1``, every vertex, points on every edge and facet, the certificates' witness
states, and local searches that try to beat each certificate:

- no evaluated state lies on the wrong side of a certified value (``TOL``);
- every certified gap is at most ``GAP`` and the witness state lies in ``X1`` with the
  independent ratio there equal to ``witness_value`` (``WITNESS``).

The CI version checks a few instances with modest grids; the larger run is
``HCMPC_CROSSCHECK_SLOW=1 pytest -m slow tests/certificates/test_global_crosscheck.py``.

Discrepancies this search found at commit a9fcbf6 (instances are reproducible from their
:class:`~independent.Case`, ``build_problem(case)`` gives the data); both were fixed in
e25acb7 (an alpha within the proof tolerance of 0 is not certified; every witness is
re-evaluated by the QP solvers) and both instances are regular CI cases now:

1. ``Case(3, 2, 1, 6, 4, "cis")`` (also (5, 3) at earlier commits): the vertex
   ``v = (-0.968222140215818, -0.250610569208067)`` of the maximal control invariant ``X1``
   admits exactly one input, ``u = 0.08133525``, and ``A v + B u = v``: the closed loop
   from ``v`` stays at ``v`` (``J = inf``), ``V_Nt^Nt(x_s) - V_{Nt-1}(x_s) = lambda_0`` there
   and alpha is 0 in theory (``alpha_rdp`` is reported as -0.0, not certified). The library
   certifies ``alpha_implicit = 1.48e-9`` (1.06e-9 at earlier commits; just above its
   ``ALPHA_TOL = 1e-9``) with ``gap 0`` and its witness 4e-14 from ``v``, where the
   independent ``1 - ratio`` is -1.8e-15 (the library's own ``decompose()``: -1.4e-12).
   Closed loops from ``X1``'s vertices reach ``v`` and end "inaccurate".
2. ``Case(4, 2, 1, 6, 2, "cis")``: ``alpha_implicit`` reports ``witness_value =
   0.347359055927176`` with ``gap 0`` at ``witness_state = (0.5647414238660264,
   1.6957047233245461)``, but the ratio there is ``0.3473605616241`` (independent and the
   library's own ``decompose()``), 1.5e-6 away; the true inf is about ``0.3473590765`` at
   ``(0.5647414297079805, 1.6957046894022214)`` (3.4e-8 away: the ratio is that steep), so
   the value stays on the safe side but the claimed gap 0 is not established. Commit 6097392
   reported ``0.3473590764935`` with an exact witness; the relaxed-feasibility retry of the
   partition (dafd9be) moved it. The same for ``delta`` on ``Case(12, 2, 1, 6, 4, "cis")``
   (witness value 10.748634759, ratio at the witness 10.748578495; 6097392 gave
   10.748632004568, exact) and ``Case(13, 2, 1, 6, 2, "cis")`` (16.786433900 vs 16.786323434).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import pytest
from independent import (
    CLAIMS,
    Case,
    LQInstance,
    NoInstance,
    RatioEvaluator,
    SolveFailed,
    build_problem,
    certified_case,
    dense_search,
)

from hcmpc.checks import check_control_invariance

#: solver accuracy allowance of a "wrong side" verdict (ratios are O(1))
TOL = 1e-8
#: largest certified gap (the default tolerance 1e-6, plus round-off of |value - witness|)
GAP = 1e-6 + 1e-12
#: independent ratio at the witness state vs the reported witness value
WITNESS = 1e-6
#: a certified alpha needs every evaluated 1 - ratio above this (alpha = 0 within round-off is
#: no certificate: the issue's "exact-zero case")
ZERO = 1e-8
#: certificates checked when certified, and constants checked when reported
CERTS = ("alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit")
CONSTANTS = {"delta": ("delta", "sup"), "kappa": ("kappa", "inf")}


@dataclass
class Finding:
    """One disagreement between the library and the independent search (with the state)."""

    case: str
    name: str
    what: str
    state: list[float] | None = None
    independent: float | None = None
    library: float | None = None

    def __str__(self) -> str:
        return (f"{self.case} {self.name}: {self.what} (x = {self.state}, independent "
                f"{self.independent!r}, library {self.library!r})")


@dataclass
class Outcome:
    case: Case
    checked: dict[str, tuple[float, float]] = field(default_factory=dict)  # value, worst c(x)
    findings: list[Finding] = field(default_factory=list)
    evaluated: int = 0
    solve_failures: list[str] = field(default_factory=list)
    cells: int = 0
    max_kkt: float = 0.0


def claimed(report) -> dict[str, tuple[float, float | None, np.ndarray | None, float | None]]:
    """``name -> (value, witness_value, witness_state, gap)`` of what the report certifies."""
    out = {}
    for name in CERTS:
        c = report[name]
        if c.status == "certified":
            out[name] = (c.value, c.witness_value, c.witness_state, c.gap)
    ev = report.evidence
    for name, (ratio, direction) in CONSTANTS.items():
        value = report.constants.get(name)
        if value is None:
            continue
        s = ev.ratios[ratio].side(direction) if ev is not None and ratio in ev.ratios else None
        if s is not None and not s.proven:
            continue
        w_state = None if s is None else s.witness_state
        w_value = None if s is None else s.witness_value
        if name == "delta" and w_value is not None:
            w_value = max(0.0, w_value)
        out[name] = (value, w_value, w_state, None if s is None else s.gap)
    return out


def crosscheck(case: Case, **search) -> Outcome:
    """Certify ``case`` and search every claimed value with the independent evaluator."""
    problem, _, report = certified_case(case)
    assert check_control_invariance(problem).invariant is True
    out = Outcome(case, cells=int(report.evidence_details.get("cells", 0)))
    if report.method != "global":
        out.findings.append(Finding(case.label, "method", f"method {report.method!r}"))
        return out
    inst = LQInstance.from_problem(problem)
    claims = claimed(report)
    witnesses = [w for (_, _, w, _) in claims.values() if w is not None]
    res = dense_search(inst, {n: CLAIMS[n] for n in claims}, extra=witnesses,
                       seed=case.seed, **search)
    out.evaluated, out.max_kkt = res.evaluated, res.max_kkt
    out.solve_failures = res.failures  # states the independent QPs could not solve: skipped
    ev = RatioEvaluator(inst)
    for name, (value, w_value, w_state, gap) in claims.items():
        claim = CLAIMS[name]
        if name in res.worst:
            worst, x = res.worst[name]
            out.checked[name] = (value, worst)
            wrong = value - worst if claim.side == "inf" else worst - value
            if wrong > TOL * (1.0 + abs(value)):
                out.findings.append(Finding(
                    case.label, name, f"certified value on the wrong side by {wrong:.3g}",
                    x.tolist(), worst, value))
            elif name.startswith("alpha") and worst <= ZERO:
                out.findings.append(Finding(
                    case.label, name, f"alpha certified > 0 but alpha is 0 within round-off "
                    f"here (1 - ratio = {worst:.3g} <= {ZERO:g})", x.tolist(), worst, value))
        if gap is not None and not gap <= GAP:
            out.findings.append(Finding(case.label, name, f"gap {gap!r} > {GAP:g}",
                                        library=value))
        if w_state is None:
            if name in CERTS:
                out.findings.append(Finding(case.label, name, "no witness state"))
            continue
        if not inst.X1.contains(np.asarray(w_state, float)):
            out.findings.append(Finding(case.label, name, "witness state outside X1",
                                        np.asarray(w_state).tolist()))
            continue
        try:
            cw = claim.c(ev(np.asarray(w_state, float)))
        except SolveFailed as err:
            out.solve_failures.append(f"at the witness of {name}: {err}")
            continue
        if name == "delta":
            cw = max(0.0, cw)
        if w_value is None or not math.isfinite(cw) or abs(cw - w_value) > WITNESS:
            out.findings.append(Finding(case.label, name, "witness value not attained",
                                        np.asarray(w_state).tolist(), cw, w_value))
    return out


#: former discrepancy 1 (module docstring): a vertex of the maximal control invariant X1 is
#: a closed-loop equilibrium, so alpha is 0 in theory; nothing positive may be certified
EQUILIBRIUM_VERTEX = pytest.param(Case(3, 2, 1, 6, 4, "cis"), id="cis-nx2-nu1-N6-Nt4-s3")
#: former discrepancy 2 (module docstring): the witness value must be the ratio at the witness
WITNESS_OFF = pytest.param(Case(4, 2, 1, 6, 2, "cis"), id="cis-nx2-nu1-N6-Nt2-s4")
CI_CASES = [
    Case(11, 2, 1, 4, 2, "box"),
    Case(7, 2, 1, 4, 2, "cis"),
    Case(6, 2, 1, 6, 4, "polytope"),
    Case(5, 3, 1, 4, 2, "polytope"),
    EQUILIBRIUM_VERTEX,
    WITNESS_OFF,
]
CI_SEARCH = {"per_axis": 9, "per_edge": 6, "per_facet": 6, "starts": 1, "nm_evals": 30,
             "edge_evals": 15}


@pytest.mark.parametrize("case", CI_CASES, ids=lambda c: getattr(c, "label", None))
def test_global_certificates_agree_with_independent_search(case):
    out = crosscheck(case, **CI_SEARCH)
    assert not out.findings, "\n".join(map(str, out.findings))
    assert out.checked, f"{case.label}: nothing certified to check"


def test_independent_solvers_agree():
    """qpOASES (the evaluator's solver) and OSQP (eps 1e-11, polished) agree to 1e-8.

    OSQP (first order) does not always reach 1e-11 at vertices where constraints are
    degenerate; those states are skipped, most must compare.
    """
    inst = LQInstance.from_problem(build_problem(Case(4, 2, 1, 6, 2, "cis")))
    a, b = RatioEvaluator(inst), RatioEvaluator(inst, "osqp")
    rng = np.random.default_rng(0)
    pts = [*inst.X1.vertices(), *(inst.X1.retract(rng.uniform(-2, 2, 2)) for _ in range(6))]
    compared = 0
    for x in pts:
        ra = a(x)
        assert ra.kkt < 1e-9
        try:
            rb = b(x)
        except SolveFailed:
            continue
        compared += 1
        for k in ra.values:
            assert abs(ra.values[k] - rb.values[k]) < 1e-8, (x, k, ra.values[k], rb.values[k])
    assert compared >= 0.7 * len(pts)


SLOW_CASES = [Case(s, nx, nu, N, Nt, kind)
              for s, (nx, nu, kind) in enumerate([(2, 1, "box"), (2, 2, "tight-box"),
                                                  (2, 1, "cis"), (2, 1, "polytope"),
                                                  (3, 1, "tight-box"), (3, 2, "box"),
                                                  (3, 1, "polytope"), (3, 2, "polytope"),
                                                  (3, 1, "cis")] * 2, start=100)
              for (N, Nt) in ([(3, 2), (5, 3), (6, 5)] if s % 2 else [(4, 2), (6, 4), (6, 2)])]


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("HCMPC_CROSSCHECK_SLOW"),
                    reason="set HCMPC_CROSSCHECK_SLOW=1 for the larger cross-check")
@pytest.mark.parametrize("case", SLOW_CASES, ids=lambda c: c.label)
def test_global_certificates_agree_slow(case):
    try:
        out = crosscheck(case, per_axis=21, per_edge=20, per_facet=30, starts=3, nm_evals=120,
                         edge_evals=40)
    except NoInstance as err:
        pytest.skip(str(err))
    assert not out.findings, "\n".join(map(str, out.findings))
