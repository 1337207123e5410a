"""Evidence: the extremes of every ratio over a set of states, with what they rest on.

Every evidence strategy (:mod:`~hcmpc.certificates.evidence.exact1d` for one-dimensional
LQ problems, :mod:`~hcmpc.certificates.evidence.global_` for LQ problems in any
dimension, :mod:`~hcmpc.certificates.evidence.estimate` for sampled estimates and
:func:`over_points` along a trajectory) returns an :class:`Evidence`: for each
ratio an :class:`Extreme` with an ``inf`` and a ``sup`` :class:`Side`.

A side has a *safe* ``value`` (for a sup: never below the true sup when
``proven``) and a ``witness_value`` attained at ``witness_state``. For exact and
trajectory evidence both coincide; for global evidence the gap between them
is at most the tolerance; for estimates ``value`` is the extreme seen and
nothing is proven.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hcmpc.certificates.evidence.decomposition import Decomposition, decompose
from hcmpc.certificates.formulas.ratios import Ratio
from hcmpc.controller import HCMPC
from hcmpc.exceptions import HCMPCError
from hcmpc.solution import Solution

#: ``progress(message, fraction)`` callbacks of the evidence strategies
Progress = Callable[[str, float], None]

#: evidence methods, from strongest to weakest
METHODS = ("exact", "global", "trajectory", "estimate")


@dataclass
class Side:
    """One side (``"inf"`` or ``"sup"``) of one ratio over a set of states.

    Attributes
    ----------
    direction : str
    value : float
        Safe side (proven bound when ``proven``), NaN when unavailable.
    witness_value : float
        Attained at ``witness_state``.
    witness_state : ndarray or None
    proven : bool
        ``value`` is a bound over the whole set (exact or global evidence).
    reason : str
        Why the side is unavailable or not proven.
    """

    direction: str
    value: float = float("nan")
    witness_value: float = float("nan")
    witness_state: np.ndarray | None = None
    proven: bool = False
    reason: str = ""

    @property
    def available(self) -> bool:
        return bool(np.isfinite(self.value))

    @property
    def gap(self) -> float:
        """``|value - witness_value|`` (0 for exact and pointwise evidence)."""
        if not (np.isfinite(self.value) and np.isfinite(self.witness_value)):
            return float("inf")
        return abs(self.value - self.witness_value)

    def update(self, value: float, state: np.ndarray) -> None:
        """Pointwise evidence: keep the more extreme value (safe side = witness side)."""
        better = (not np.isfinite(self.value) or
                  (value < self.value if self.direction == "inf" else value > self.value))
        if better:
            self.value = self.witness_value = float(value)
            self.witness_state = np.array(state, dtype=float)


@dataclass
class Extreme:
    """Both sides of one ratio and the bookkeeping of the states examined."""

    inf: Side = field(default_factory=lambda: Side("inf"))
    sup: Side = field(default_factory=lambda: Side("sup"))
    n_states: int = 0
    n_discarded: int = 0
    n_failed: int = 0

    def side(self, direction: str) -> Side:
        return self.inf if direction == "inf" else self.sup

    @property
    def empty(self) -> bool:
        return not (self.inf.available or self.sup.available)

    def update(self, value: float, state: np.ndarray) -> None:
        self.n_states += 1
        self.inf.update(value, state)
        self.sup.update(value, state)


@dataclass
class Evidence:
    """Extremes of every named ratio, the method and what it rests on.

    Attributes
    ----------
    method : str
        ``exact``, ``global``, ``trajectory`` or ``estimate``.
    ratios : dict of Extreme
    n_states : int
        States (or cells, for the global method) examined.
    failures : list of str
        Auxiliary solves that failed (each makes its ratios unavailable there).
    tolerance : float
        Proof tolerance of global evidence (gap between safe side and witness).
    statement : str
        What the evidence means (the probabilistic statement of an estimate).
    details : dict
        Method-specific numbers (cells, pieces, samples, confidence, timings).
    """

    method: str
    ratios: dict[str, Extreme] = field(default_factory=dict)
    n_states: int = 0
    failures: list[str] = field(default_factory=list)
    tolerance: float = 0.0
    statement: str = ""
    details: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> Extreme:
        return self.ratios.setdefault(name, Extreme())

    @property
    def proven(self) -> bool:
        return self.method in ("exact", "global")


def failed_evidence(method: str, ratios: dict[str, Ratio], err: Exception) -> Evidence:
    """Evidence where no ratio could be evaluated, each side giving the reason and the state."""
    ev = Evidence(method, failures=[str(err)])
    state = getattr(err, "state", None)
    for name in ratios:
        for side in (ev[name].inf, ev[name].sup):
            side.reason = str(err)
            side.witness_state = None if state is None else np.asarray(state, dtype=float)
    return ev


def record(ev: Evidence, ratios: dict[str, Ratio], d: Decomposition, threshold: float) -> None:
    """Add one state's ratios to pointwise evidence (denominators below ``threshold`` skipped)."""
    for name, ratio in ratios.items():
        entry = ev[name]
        pair = d.ratio(ratio)
        if pair is None or not (np.isfinite(pair[0]) and np.isfinite(pair[1])):
            entry.n_failed += 1
            continue
        num, den = pair
        if abs(den) <= threshold or den == 0.0:
            entry.n_discarded += 1
            continue
        entry.update(num / den, d.x)


def over_points(mpc: HCMPC, states: Sequence[np.ndarray] | np.ndarray, ratios: dict[str, Ratio],
                threshold: float = 1e-5, method: str = "trajectory",
                hc_solutions: list[Solution] | None = None,
                decs: list[Decomposition] | None = None,
                progress: Progress | None = None) -> tuple[Evidence, list[Decomposition]]:
    """Pointwise evidence over given states (a closed-loop trajectory or samples).

    ``hc_solutions[i]`` (a closed loop's open-loop solutions) is reused as the HC
    solution at ``states[i]``, and ``hc_solutions[i+1]`` as the one at its
    successor when the plant was nominal. Decompositions are appended to
    ``decs`` as they are made (so an interrupted run keeps them).
    """
    ev = Evidence(method)
    decs = [] if decs is None else decs
    for i, x in enumerate(states):
        if progress is not None:
            progress(f"{method}: state {i + 1} of {len(states)}", i / max(1, len(states)))
        x = np.asarray(x, dtype=float)
        hc = None if hc_solutions is None else hc_solutions[i]
        hc_next = None
        if (hc is not None and hc_solutions is not None and i + 1 < len(hc_solutions)
                and np.allclose(hc_solutions[i + 1].x0, hc.states[1], rtol=0, atol=1e-12)):
            hc_next = hc_solutions[i + 1]
        try:
            d = decompose(mpc, x, hc=hc, hc_next=hc_next)
        except HCMPCError as err:
            ev.failures.append(f"hc at {np.round(x, 6).tolist()}: {err}")
            for name in ratios:
                ev[name].n_failed += 1
            continue
        ev.n_states += 1
        record(ev, ratios, d, threshold)
        ev.failures.extend(d.failures)
        decs.append(d)
    for name in ratios:
        ev[name]
    return ev, decs
