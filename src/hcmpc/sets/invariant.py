"""The maximal control invariant subset of a polytope, for linear dynamics.

Assumption 2 of the paper asks for a near-term set ``X1`` that is control
invariant under ``U``. For ``x+ = A x + B u`` with polytopic ``X`` and ``U``
the largest such subset of ``X`` is the limit of the pre-set recursion

.. math::

    \\Omega_0 = X, \\qquad \\Omega_{k+1} = \\Omega_k \\cap \\mathrm{Pre}(\\Omega_k), \\qquad
    \\mathrm{Pre}(\\Omega) = \\{x : \\exists u \\in U,\\ A x + B u \\in \\Omega\\},

each step the projection onto ``x`` of ``{(x, u) : x in Omega_k, u in U,
A x + B u in Omega_k}`` (vertices by cddlib, projected, hulled again, redundant
rows removed by LP). The outer iterates all contain the maximal set; when one
satisfies ``Omega_k ⊆ Pre(Omega_k)`` it *is* the maximal set. Where the
recursion only converges in the limit (the scalar ``x+ = a x + u`` with
``|a| > 1`` and a loose ``X`` is the simplest case), the limit is extrapolated
from facets that converge geometrically, verified, and proven maximal by a
contraction test (:mod:`hcmpc.sets._invariant_steps`). When neither finishes
within the iteration and facet budgets the result is an inner approximation
that is still control invariant (the sets ``Omega ∩ Pre^i({x_e})`` grown from an
equilibrium), reported with ``converged=False`` and ``maximal=False``.

Every returned set has passed the vertex check: each vertex ``v`` has an input
``u in U`` with ``A v + B u`` in the set (one LP per vertex, tolerance
``tol * (1 + max |h_X|)``); since ``Pre`` of a convex set is convex, this proves
invariance of the whole polytope. Nonlinear dynamics are out of scope for this
exact computation.

With a bounded additive disturbance ``x+ = A x + B u + w``, ``w in W``
(``disturbance``), the same recursion with the robust pre-set
``Pre_W(Omega) = Pre(Omega ⊖ W)`` (a Pontryagin difference) gives the maximal
*robust* control invariant subset: every state of it has an input that keeps
the successor in it for every ``w in W``; the vertex check reads ``Omega ⊖ W``
(:mod:`hcmpc.sets._invariant_steps`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.models.dynamics import Dynamics, LinearDynamics
from hcmpc.sets import _invariant_cache as _cache
from hcmpc.sets import _invariant_steps as steps
from hcmpc.sets import _polyhedra as poly
from hcmpc.sets.base import Constraint
from hcmpc.sets.polyhedral import Polytope
from hcmpc.sets.options import InvariantSetOptions

logger = logging.getLogger(__name__)

#: the message for nonlinear models
NONLINEAR_MESSAGE = (
    "the exact control invariant set computation needs linear dynamics x+ = A x + B u; "
    "nonlinear models are out of scope for it: compute an invariant set with another tool "
    "and give it as kind = \"polytope\" (H, h), then check it with hcmpc certify"
)


class InvariantSetError(HCMPCError):
    """No control invariant set could be produced (the message says why and what to change)."""


@dataclass(frozen=True, eq=False)
class InvariantSetResult:
    """A verified control invariant polytope ``{x : H x <= h}`` and how it was found.

    Attributes
    ----------
    H, h : ndarray
        Normalised facets (``||H_i|| = 1``), redundant rows removed.
    iterations : int
        Pre-set iterations of the outer recursion that were run.
    converged : bool
        The recursion reached its fixed point (``Omega_k ⊆ Pre(Omega_k)``), or
        its limit was identified and proven.
    maximal : bool
        The set is the maximal control invariant subset of ``X`` (up to ``tol``).
    n_facets, n_vertices : int
    volume : float or None
        Length, area or volume for ``nx <= 3``; None in higher dimensions.
    verified : bool
        Every vertex has an input in ``U`` keeping ``A x + B u`` in the set
        (always True: an unverified set is never returned).
    margin : float
        Worst vertex margin of that check (``<= tol * (1 + max |h_X|)``).
    method : str
        ``"pre-set recursion"``, ``"extrapolated limit"`` or ``"inner recursion"``.
    reason : str
        One sentence: why the computation stopped and what the result is.
    gap : float
        How far the last outer iterate (which contains the maximal set)
        crosses a facet of the result: 0 when the result is maximal, otherwise
        an indication of what the inner approximation may miss.
    iterates : tuple of Polytope
        The outer iterates ``Omega_0 = X, Omega_1, ...`` (for plots).
    seconds : float
        Computation time (0 for a cache hit is not assumed: it is the stored time).
    from_cache : bool
    robust : bool
        Robust to the disturbance set ``W`` the computation was given: invariant
        for ``x+ = A x + B u + w`` for every ``w in W``.
    """

    H: np.ndarray
    h: np.ndarray
    iterations: int
    converged: bool
    maximal: bool
    n_facets: int
    n_vertices: int
    volume: float | None
    verified: bool
    margin: float
    method: str
    reason: str
    gap: float
    iterates: tuple[Polytope, ...] = field(repr=False)
    seconds: float = 0.0
    from_cache: bool = False
    robust: bool = False

    @property
    def dim(self) -> int:
        return int(self.H.shape[1])

    def polytope(self, name: str = "X1") -> InvariantPolytope:
        """The set as a constraint (an :class:`InvariantPolytope` carrying this result)."""
        return InvariantPolytope(self.H, self.h, name=name, result=self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the iterates)."""
        return {
            "H": self.H.tolist(), "h": self.h.tolist(), "iterations": self.iterations,
            "converged": self.converged, "maximal": self.maximal, "n_facets": self.n_facets,
            "n_vertices": self.n_vertices, "volume": self.volume, "verified": self.verified,
            "margin": self.margin, "method": self.method, "reason": self.reason, "gap": self.gap,
            "seconds": self.seconds, "from_cache": self.from_cache, "robust": self.robust,
        }

    def to_toml(self, name: str = "X1") -> str:
        """A ``[sets.NAME]`` table with ``kind = "polytope"`` (numbers written exactly)."""
        def num(v: float) -> str:
            return repr(float(v) + 0.0)  # + 0.0 turns -0.0 into 0.0

        rows = ",\n".join("    [" + ", ".join(num(v) for v in row) + "]" for row in self.H)
        offsets = ", ".join(num(v) for v in self.h)
        return f'[sets.{name}]\nkind = "polytope"\nH = [\n{rows},\n]\nh = [{offsets}]\n'

    def summary(self) -> str:
        """One line: facets, iterations, volume and status."""
        size = {1: "length", 2: "area", 3: "volume"}.get(self.dim, "volume")
        vol = f", {size} {self.volume:.6g}" if self.volume is not None else ""
        state = "maximal" if self.maximal else "inner approximation (not maximal)"
        state += " robust" if self.robust else ""
        when = "from the cache" if self.from_cache else f"{self.seconds:.3g} s"
        return (f"{state}, {self.n_facets} facets, {self.n_vertices} vertices{vol}, "
                f"{self.iterations} iterations ({self.method}, {when})")


@dataclass(frozen=True, eq=False)
class InvariantPolytope(Polytope):
    """A :class:`Polytope` computed by :func:`control_invariant_set`; ``result`` says how."""

    result: InvariantSetResult | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.result, InvariantSetResult):
            raise ConfigError(self.name, "an InvariantPolytope needs the InvariantSetResult it "
                              "comes from; build it with InvariantSetResult.polytope()")


# -- inputs -------------------------------------------------------------------
def linear_matrices(dynamics: Dynamics) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of linear dynamics; :class:`ConfigError` (field ``model``) otherwise."""
    if not isinstance(dynamics, LinearDynamics):
        raise ConfigError("model", f"{NONLINEAR_MESSAGE} (got {type(dynamics).__name__})")
    return dynamics.A, dynamics.B


def _checked_rows(constraint: Constraint | None, field_name: str,
                  dim: int) -> tuple[np.ndarray, np.ndarray]:
    rows = poly.polyhedral_rows(constraint)
    if rows is None:
        got = "no constraint" if constraint is None else type(constraint).__name__
        raise ConfigError(field_name, "expected a polyhedral set (a box, a polytope or an "
                          f"intersection of those), got {got}")
    H, h = rows
    if H.shape[1] != dim:
        raise ConfigError(field_name, f"expected a set in {dim} dimensions, got {H.shape[1]}")
    out = poly.normalize(H, h)
    if out is None or poly.chebyshev(*out) is None:
        raise ConfigError(field_name, "the set is empty")
    return out


# -- entry point --------------------------------------------------------------
def control_invariant_set(dynamics: Dynamics, X: Constraint, U: Constraint,
                          options: InvariantSetOptions | None = None, *,
                          cache: bool = False, progress: Any = None,
                          disturbance: Constraint | None = None) -> InvariantSetResult:
    """The maximal control invariant subset of ``X`` for ``x+ = A x + B u``, ``u in U``.

    .. math:: C_\\infty = \\{x_0 \\in X : \\exists u_0, u_1, \\ldots \\in U,\\
              x_{k+1} = A x_k + B u_k \\in X\\ \\forall k\\}

    With ``disturbance`` ``W``: the maximal robust control invariant subset, for
    ``x+ = A x + B u + w`` and every ``w in W``.

    Parameters
    ----------
    dynamics : LinearDynamics
        Nonlinear dynamics raise :class:`ConfigError` (out of scope).
    X : Box, Polytope or Intersection of those
        The bounded candidate set.
    U : Box or Polytope
        Input set (may be unbounded).
    options : InvariantSetOptions, optional
    cache : bool
        Look the result up in (and store it to) hcmpc's private cache, keyed
        by the content of ``A, B, X, U`` and the options. A cached set is
        verified again before it is returned.
    progress : callable or bool, optional
        ``progress(message, fraction)`` after each iteration of the pre-set
        recursion (``fraction``: iterations over ``max_iterations``, a bound:
        the recursion usually stops earlier); ``True`` draws a progress bar on
        stderr (:mod:`hcmpc.progress`).
    disturbance : Box or Polytope, optional
        The bounded set ``W`` of an additive disturbance.

    Returns
    -------
    InvariantSetResult

    Raises
    ------
    ConfigError
        Nonlinear dynamics, non-polyhedral, empty or unbounded ``X`` (or ``W``), bad options.
    InvariantSetError
        ``X`` contains no control invariant set, the data is out of numerical
        range, or no verified set was found within the budgets.
    """
    if progress is not None and not callable(progress):  # progress=True: a bar
        from hcmpc.progress import progress_callback

        with progress_callback(progress, "invariant", "fraction") as bar:
            return control_invariant_set(dynamics, X, U, options, cache=cache, progress=bar,
                                         disturbance=disturbance)
    opts = options if options is not None else InvariantSetOptions()
    if not isinstance(opts, InvariantSetOptions):
        raise ConfigError("options", f"expected InvariantSetOptions, got {type(opts).__name__}")
    A, B = linear_matrices(dynamics)
    nx, nu = B.shape
    Hx, hx = _checked_rows(X, "within", nx)
    Hu, hu = _checked_rows(U, "inputs", nu)
    W = None if disturbance is None else _checked_rows(disturbance, "disturbance", nx)
    try:
        if not poly.is_bounded(Hx, hx):
            raise ConfigError("within", "the candidate set X is unbounded; give it finite bounds "
                              "on every state")
        problem = steps.Problem(A, B, Hu, hu, tol=opts.tol * (1.0 + float(np.max(np.abs(hx)))),
                                W_vertices=_vertices_of(W))
        key = None
        if cache:
            key = _cache.key(A, B, Hx, hx, Hu, hu, opts, W)
            hit, usable = _cache.load(problem, key, (Hx, hx))
            if hit is not None:
                return hit
            key = key if usable else None
        result = _compute(problem, Hx, hx, opts, progress)
    except poly.NumericalRangeError as err:
        raise InvariantSetError(f"the data is out of numerical range: {err}") from err
    if key is not None:
        _cache.store(key, result)
    return result


def _vertices_of(W: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """The vertices of the disturbance set ``W`` (``None``: no disturbance); bounded or refused."""
    if W is None:
        return None
    if not poly.is_bounded(*W):
        raise ConfigError("disturbance", "the disturbance set W is unbounded; a robust set needs "
                          "a bounded W (a box)")
    return poly.vertices(*W)


def _compute(p: steps.Problem, Hx: np.ndarray, hx: np.ndarray, opts: InvariantSetOptions,
             progress: Any = None) -> InvariantSetResult:
    start = time.perf_counter()
    omega = poly.remove_redundant(Hx, hx, p.tol * 1e-2)
    iterates = [omega]
    inner: list[steps.Candidate] = []
    stop = f"the iteration budget (max_iterations = {opts.max_iterations}) ran out"
    within = -1  # the iterate the inner recursion grows in (the last one within the budgets)
    for k in range(opts.max_iterations):
        try:
            V = poly.vertices(*omega)
            nxt = p.step(omega, p.target(omega))
        except poly.NumericalRangeError as err:
            if k == 0:
                raise
            stop = f"iteration {k + 1} broke down numerically: {err}"
            break
        if nxt is None:
            if not p.robust and p.equilibrium(omega) is not None:  # {x_e} is invariant
                stop = (f"Omega_{k + 1} came out empty although an equilibrium lies in "
                        f"Omega_{k} (a numerical breakdown)")
                break
            robustly = " for every disturbance in W" if p.robust else ""
            raise InvariantSetError(
                f"Omega_{k + 1} is empty: no state of X can be kept in X by inputs in U for "
                f"{k + 1} steps{robustly}, so X contains no {_kind(p)}; enlarge X or U"
                + (", or shrink W" if p.robust else "")
            )
        if steps.crossing(nxt, V) <= p.tol:  # Omega_k ⊆ Omega_{k+1}: a fixed point
            ok, margin = p.verify(omega, V)
            if ok:
                pre = "Pre_W" if p.robust else "Pre"
                reason = (f"the pre-set recursion converged: Omega_{k} ⊆ {pre}(Omega_{k}) after "
                          f"{k} iterations, so it is the maximal {_kind(p, False)} subset of X")
                cand = steps.Candidate(omega, V, "pre-set recursion", margin)
                return _result(p, cand, iterates, k, True, True, reason, 0.0, start)
        omega = nxt
        iterates.append(omega)
        if progress is not None:
            progress(f"iteration {k + 1}: {omega[0].shape[0]} facets",
                     (k + 1) / opts.max_iterations)
        if omega[0].shape[0] > opts.max_facets:
            stop = (f"Omega_{k + 1} has {omega[0].shape[0]} facets, more than max_facets = "
                    f"{opts.max_facets}")
            within = -2
            break
        limit = p.extrapolate(iterates[-3:])
        if limit is not None:
            if limit.proven:
                reason = (f"the recursion converges geometrically; its limit, extrapolated after "
                          f"{k + 1} iterations, is {_kind(p, False)} and a contraction test "
                          f"proves it is the maximal {_kind(p, False)} subset of X")
                return _result(p, limit.candidate, iterates, k + 1, True, True, reason, 0.0, start)
            inner.append(limit.candidate)
    iterations = len(iterates) - 1
    if opts.inner_iterations:
        grown = p.inner_recursion(iterates[within], opts.inner_iterations, opts.max_facets)
        if grown is not None:
            inner.append(grown)
    if not inner:
        raise InvariantSetError(
            f"the pre-set recursion did not converge ({stop}) and no verified inner approximation "
            "was found; raise max_iterations / max_facets" + (
                " (robust sets have no inner recursion)" if p.robust else " or inner_iterations")
        )
    outer_V = poly.vertices(*iterates[-1])
    best = min(inner, key=lambda c: steps.crossing(c.rows, outer_V))
    gap = max(0.0, steps.crossing(best.rows, outer_V))
    maximal = gap <= p.tol
    reason = (f"the pre-set recursion did not converge ({stop}); the result is a "
              f"{_kind(p, False)} inner approximation ({best.method}); the last outer iterate "
              f"crosses its facets by up to {gap:.3g}")
    return _result(p, best, iterates, iterations, False, maximal, reason, gap, start)


def _kind(p: steps.Problem, noun: bool = True) -> str:
    """``"control invariant set"`` or its robust form (the adjective alone without ``noun``)."""
    adjective = "robust control invariant" if p.robust else "control invariant"
    return adjective + (" set" if noun else "")


def _result(p: steps.Problem, cand: steps.Candidate, iterates: list[tuple[np.ndarray, np.ndarray]],
            iterations: int, converged: bool, maximal: bool, reason: str, gap: float,
            start: float) -> InvariantSetResult:
    H, h = cand.rows
    nx = H.shape[1]
    vol = poly.volume(H, h, cand.vertices) if nx <= 3 else None
    result = InvariantSetResult(
        H=H, h=h, iterations=iterations, converged=converged, maximal=maximal,
        n_facets=int(H.shape[0]), n_vertices=int(cand.vertices.shape[0]), volume=vol,
        verified=True, margin=float(cand.margin), method=cand.method, reason=reason,
        gap=float(gap), iterates=tuple(Polytope(Hi, hi, name=f"Omega_{i}")
                                      for i, (Hi, hi) in enumerate(iterates)),
        seconds=time.perf_counter() - start, robust=p.robust,
    )
    logger.info("control invariant set: %s", result.summary())
    return result
