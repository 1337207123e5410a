"""One entry point for every certificate: :func:`certify`.

A priori (uniform over ``X1``; exact for one-dimensional linear-quadratic
problems, sampled otherwise) or a posteriori (along the closed loop from
``x0``, any model). Returns a :class:`CertificationReport` whose
:meth:`~CertificationReport.to_dict` is the JSON of ``hcmpc certify``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc.certificates import decomposition as dec
from hcmpc.certificates.assemble import assemble, bounds_at
from hcmpc.certificates.extremes import Extremes, RatioFn, exact_1d, over_points, sampled
from hcmpc.certificates.result import (
    Certificate,
    _json_float,
)
from hcmpc.closed_loop import ClosedLoopResult, simulate
from hcmpc.controller import HCMPC
from hcmpc.exceptions import ConfigError
from hcmpc.sets.polyhedral import Box

CERTIFICATE_NAMES = (
    "alpha_rdp", "omega_rdp", "alpha_implicit", "omega_implicit", "alpha_theorem1",
    "alpha_reduced", "alpha_theorem1_holdability", "omega_theorem2", "alpha_lcss",
)


@dataclass
class CertificationReport:
    """Every certificate, constant and bound for one ``(N, Ntilde)``."""

    N: int
    Ntilde: int
    mode: str
    method: str
    certificates: dict[str, Certificate]
    constants: dict[str, float | None]
    bounds: dict[str, Any]
    n_states: int
    notes: list[str] = field(default_factory=list)
    elapsed: float = 0.0
    #: the closed loop a posteriori certificates were read from (None a priori)
    closed_loop: ClosedLoopResult | None = field(default=None, repr=False)
    #: pointwise decompositions along that closed loop
    decompositions: list = field(default_factory=list, repr=False)
    extremes: Extremes | None = field(default=None, repr=False)

    def __getitem__(self, name: str) -> Certificate:
        return self.certificates[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "N": self.N,
            "Ntilde": self.Ntilde,
            "mode": self.mode,
            "method": self.method,
            "n_states": self.n_states,
            "certificates": {k: v.to_dict() for k, v in self.certificates.items()},
            "constants": {k: _json_float(v) for k, v in self.constants.items()},
            "bounds": {k: (v if isinstance(v, (bool, dict)) else _json_float(v))
                       for k, v in self.bounds.items()},
            "notes": self.notes,
            "elapsed_s": self.elapsed,
        }


def ratio_set(N: int, Nt: int, with_lcss: bool) -> dict[str, RatioFn]:
    """Every pointwise ratio the certificates of ``(N, Ntilde)`` extremise."""
    ratios: dict[str, RatioFn] = {
        "rdp": dec.rdp,
        "implicit_alpha": dec.implicit_alpha,
        "implicit_omega": dec.implicit_omega,
        "delta": dec.delta,
        "kappa": dec.kappa,
    }
    for n in range(N - Nt + 1):
        ratios[f"c1[{n}]"] = dec.c1(n)
        ratios[f"c3[{n}]"] = dec.c3(n)
    for n in range(Nt):
        ratios[f"c2[{n}]"] = dec.c2(n)
        ratios[f"c4[{n}]"] = dec.c4(n)
    if with_lcss:
        ratios["lcss_eq1"] = dec.lcss_eq1
        for i in range(N - Nt + 1):
            ratios[f"lcss_eq2[{i}]"] = dec.lcss_eq2(i)
    return ratios


def _check_sigmas(sigmas) -> tuple[float, float, float, float] | None:
    if sigmas is None:
        return None
    values = tuple(float(s) for s in sigmas)
    if len(values) != 4:
        raise ConfigError("certify.sigma", f"expected four values s1,s2,s3,s4, got {len(values)}")
    for i, s in enumerate(values, start=1):
        if not (math.isfinite(s) and 0.0 < s < 1.0):
            raise ConfigError(f"certify.sigma{i}", f"decay rates must lie in (0, 1), got {s}")
    return values  # type: ignore[return-value]


def certify(
    mpc: HCMPC,
    mode: str = "a-priori",
    x0=None,
    sigmas=None,
    delta_method: str = "direct",
    holdability_c: float | None = None,
    epsilon: float | None = None,
    threshold: float = 1e-5,
    steps: int = 200,
    method: str = "auto",
    samples: int = 256,
    discard: str = "term",
    bridge=None,
    with_lcss: bool = True,
    simulate_x0: bool = True,
    reuse: CertificationReport | None = None,
) -> CertificationReport:
    """Compute every certificate of the paper for ``mpc``'s ``(N, Ntilde)``.

    The auxiliary problems are solved by ``mpc``'s (auxiliary) backend, built
    once per horizon. For nonlinear models ``ipopt-compiled`` (IPOPT on
    compiled, disk-cached derivative kernels, tolerance 1e-10) is about 2.5x
    faster than ``ipopt`` on the quadrotor; ``fatrop`` converges only to 1e-6,
    too loosely for value-function differences, and ``rti`` is refused.

    Parameters
    ----------
    mpc : HCMPC
    mode : {"a-priori", "a-posteriori"}
    x0 : array_like, optional
        Bounds are reported at ``x0``; required a posteriori (the trajectory
        starts there).
    sigmas : (s1, s2, s3, s4), optional
        Decay rates for the a priori constants ``C1..C4`` (Section VI-A). A
        posteriori, ``sigma1, sigma2`` are estimated and ``s3, s4`` (if
        given) are used for Theorem 2.
    delta_method : {"direct", "holdability"}
        ``delta`` for Theorem 1: eq:VtildeVdiff1 or Proposition 4.
    holdability_c, epsilon : float, optional
        Local constant ``c`` (computed when omitted) and radius of eq:eps.
    threshold : float
        Denominators below it are discarded (and counted).
    steps : int
        Closed-loop steps (a posteriori, and for ``J`` at ``x0``).
    method : {"auto", "exact", "sampled"}
        A priori method; ``auto`` is exact for one-dimensional LQ problems.
    samples : int
        Sobol samples for the sampled method.
    discard : {"estimate", "term"}
        Reading of the denominator rule a posteriori (module
        :mod:`hcmpc.certificates.aposteriori`).
    bridge : callable, optional
        Holding bridge for Proposition 4 (default:
        :func:`~hcmpc.certificates.holdability.default_bridge`).
    reuse : CertificationReport, optional
        An a posteriori report of the same controller and ``x0``: its closed
        loop and decompositions are reused, so only the constants are
        recomputed (e.g. with another ``discard`` reading or ``sigmas``).
    """
    start = time.perf_counter()
    if mode not in ("a-priori", "a-posteriori"):
        raise ConfigError("certify.mode", f"expected 'a-priori' or 'a-posteriori', got {mode!r}")
    if delta_method not in ("direct", "holdability"):
        raise ConfigError("certify.delta", f"expected 'direct' or 'holdability', got {delta_method!r}")
    if not (math.isfinite(threshold) and threshold >= 0):
        raise ConfigError("certify.threshold", f"expected a finite value >= 0, got {threshold}")
    sig = _check_sigmas(sigmas)
    for label, solver in (("solver.backend", mpc.solver), ("solver.aux_backend", mpc.tail())):
        if getattr(solver, "is_approximate", False):
            raise ConfigError(label, f"certificates take differences of converged value functions; "
                              f"backend {solver.backend_name!r} returns approximate iterates. Use a "
                              "converged backend (daqp for QPs; ipopt or ipopt-compiled for NLPs)")
    N, Nt = mpc.N, mpc.Ntilde
    problem = mpc.problem
    notes: list[str] = []
    x0_arr = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if x0_arr is not None:
        if x0_arr.size != problem.nx:
            raise ConfigError("x0", f"expected {problem.nx} entries, got {x0_arr.size}")
        if mode == "a-priori" and not problem.X1.contains(x0_arr):
            raise ConfigError("x0", f"x0 = {x0_arr.tolist()} lies outside X1; the a priori "
                                    "certificates hold for states in X1 only")
    run = None
    if mode == "a-posteriori" and reuse is not None:
        if reuse.mode != mode or reuse.extremes is None or (reuse.N, reuse.Ntilde) != (N, Nt):
            raise ConfigError("certify.reuse", "reuse needs an a posteriori report of the same "
                                               "(N, Ntilde)")
        run, ext, decs, used = reuse.closed_loop, reuse.extremes, reuse.decompositions, "trajectory"
        if x0_arr is None or run is None or not np.allclose(run.states[0], x0_arr):
            raise ConfigError("certify.reuse", "the reused report starts from another x0")
    elif mode == "a-posteriori":
        if x0_arr is None:
            raise ConfigError("x0", "a posteriori certification needs x0 (the trajectory start)")
        run = simulate(mpc, x0_arr, steps, keep_solutions=True)
        if not run.success:
            notes.append(f"closed loop stopped early: {run.message}")
        last = run.converged_step if run.converged_step is not None else run.steps
        states = run.states[: min(last, len(run.solutions))]
        ext, decs = over_points(mpc, states, ratio_set(N, Nt, with_lcss), threshold,
                                method="trajectory", with_lcss=with_lcss,
                                hc_solutions=run.solutions[: len(states)])
        used = "trajectory"
    else:
        one_d = problem.nx == 1 and isinstance(problem.X1, Box) and problem.hc().is_linear_quadratic
        if method == "exact" and not one_d:
            raise ConfigError("certify.method", "the exact method needs a one-dimensional LQ problem "
                                                "with a box X1; use 'sampled'")
        if method == "auto":
            method = "exact" if one_d else "sampled"
        if method == "exact":
            ext = exact_1d(mpc, ratio_set(N, Nt, with_lcss), threshold=0.0, with_lcss=with_lcss)
        elif method == "sampled":
            ext = sampled(mpc, ratio_set(N, Nt, with_lcss), n_samples=samples, threshold=threshold,
                          refine=("rdp", "implicit_alpha", "implicit_omega", "delta"),
                          with_lcss=with_lcss)
        else:
            raise ConfigError("certify.method", f"expected auto, exact or sampled, got {method!r}")
        decs = []
        used = method
    certs, constants = assemble(mpc, ext, used, sig, delta_method, holdability_c, epsilon, notes,
                                 decs if mode == "a-posteriori" else None, threshold, discard, bridge,
                                 with_lcss)
    bounds = bounds_at(mpc, certs, x0_arr, run, steps if simulate_x0 else 0)
    if ext.failures:
        notes.append(f"{len(ext.failures)} auxiliary solves failed, e.g. {ext.failures[0]}")
    return CertificationReport(N, Nt, mode, used, certs, constants, bounds, ext.n_states, notes,
                               time.perf_counter() - start, run, decs, ext)
