"""Constraint schedules: which set constrains which predicted state.

A schedule is an ordered list of segments ``(constraint, length)`` that covers
the predicted states ``x_1 .. x_N`` exactly. The HC-MPC problem eq:VN_Ntilde
is the two-segment schedule ``[(X1, N - Ntilde + 1), (X2, Ntilde - 1)]``, the
UC-MPC problem eq:VN is ``[(X2, M)]``; more segments give "multiple constraint
horizons".
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from hcmpc.exceptions import ConfigError
from hcmpc.sets.base import Constraint


@dataclass(frozen=True)
class Segment:
    """``length`` consecutive predicted states constrained by ``constraint``.

    ``constraint=None`` leaves those states unconstrained (the a posteriori
    examples interpret ``X2`` as the whole domain ``D``). ``penalty`` makes the
    segment soft: its rows are relaxed by slacks with this exact-penalty weight
    (:mod:`hcmpc.sets.soft`); ``None`` keeps them hard.
    """

    constraint: Constraint | None
    length: int
    label: str = ""
    penalty: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.length, int) or self.length < 0:
            raise ConfigError(
                f"schedule.{self.label or 'segment'}.length",
                f"expected an integer >= 0, got {self.length!r}",
            )
        if self.penalty is not None and not (isinstance(self.penalty, (int, float))
                                             and 0.0 < self.penalty < float("inf")):
            raise ConfigError(f"sets.{self.label or 'segment'}.penalty",
                              f"expected a finite number > 0, got {self.penalty!r}")

    @property
    def soft(self) -> bool:
        """Whether the segment's rows are relaxed by penalised slacks."""
        return self.penalty is not None and self.constraint is not None


@dataclass(frozen=True)
class ConstraintSchedule:
    """Ordered segments covering ``x_1 .. x_N``; ``N`` is the sum of lengths."""

    segments: tuple[Segment, ...]
    name: str = ""

    def __post_init__(self) -> None:
        segments = tuple(s for s in self.segments if s.length > 0)
        if not segments:
            raise ConfigError("schedule", "a schedule needs at least one predicted state")
        dims = {s.constraint.dim for s in segments if s.constraint is not None}
        if len(dims) > 1:
            raise ConfigError("schedule", f"segments constrain states of different sizes {sorted(dims)}")
        object.__setattr__(self, "segments", segments)

    @property
    def horizon(self) -> int:
        return sum(s.length for s in self.segments)

    def constraint_at(self, j: int) -> Constraint | None:
        """Constraint on predicted state ``x_j``, ``1 <= j <= N``."""
        if not 1 <= j <= self.horizon:
            raise IndexError(f"predicted state index {j} outside 1..{self.horizon}")
        end = 0
        for seg in self.segments:
            end += seg.length
            if j <= end:
                return seg.constraint
        raise AssertionError("unreachable")  # pragma: no cover

    def constraints(self) -> list[Constraint | None]:
        """Constraint on each of ``x_1 .. x_N``."""
        out: list[Constraint | None] = []
        for seg in self.segments:
            out.extend([seg.constraint] * seg.length)
        return out

    @property
    def key(self) -> tuple:
        """Hashable identity used to cache built solvers."""
        return tuple((id(s.constraint), s.length, s.penalty) for s in self.segments)

    @property
    def is_soft(self) -> bool:
        """Whether some segment is soft (:attr:`Segment.soft`)."""
        return any(s.soft for s in self.segments)

    def penalties(self) -> list[float | None]:
        """The penalty of each of ``x_1 .. x_N`` (``None``: hard or unconstrained)."""
        out: list[float | None] = []
        for seg in self.segments:
            out.extend([seg.penalty if seg.soft else None] * seg.length)
        return out

    def hardened(self) -> ConstraintSchedule:
        """The same schedule with every segment hard (the problem a soft one relaxes)."""
        return ConstraintSchedule(tuple(replace(s, penalty=None) for s in self.segments),
                                  self.name)

    def relaxed(self) -> ConstraintSchedule:
        """The schedule without its soft segments' constraints (what a soft solution must
        satisfy exactly; the soft rows are read as slacks instead)."""
        return ConstraintSchedule(tuple(
            replace(s, constraint=None, penalty=None) if s.soft else s for s in self.segments),
            self.name)

    @property
    def is_affine(self) -> bool:
        return all(s.constraint is None or s.constraint.is_affine for s in self.segments)


def hc_schedule(X1: Constraint, X2: Constraint | None, N: int, Ntilde: int,
                penalties: tuple[float | None, float | None] = (None, None)) -> ConstraintSchedule:
    """Schedule of the HC-MPC problem eq:VN_Ntilde.

    ``X1`` on ``x_1 .. x_{N-Ntilde+1}`` (eq:cbf_constr), ``X2`` on
    ``x_{N-Ntilde+2} .. x_N`` (eq:ctr2); valid for ``N >= 2``, ``2 <= Ntilde <= N``.
    ``penalties`` soften ``X1`` and ``X2`` (``None``: hard; :mod:`hcmpc.sets.soft`).
    """
    check_hc_horizons(N, Ntilde)
    return ConstraintSchedule(
        (Segment(X1, N - Ntilde + 1, "X1", penalties[0]),
         Segment(X2, Ntilde - 1, "X2", penalties[1])),
        name=f"HC(N={N}, Ntilde={Ntilde})",
    )


def uc_schedule(X2: Constraint | None, M: int, penalty: float | None = None) -> ConstraintSchedule:
    """Schedule of the UC-MPC problem eq:VN: ``X2`` on all ``M >= 1`` predicted states
    (soft with ``penalty``)."""
    if not isinstance(M, int) or isinstance(M, bool) or M < 1:
        raise ConfigError("M", f"the UC-MPC horizon must be an integer >= 1, got {M!r}")
    return ConstraintSchedule((Segment(X2, M, "X2", penalty),), name=f"UC(M={M})")


def check_hc_horizons(N: object, Ntilde: object) -> None:
    """Raise :class:`ConfigError` unless ``N >= 2`` and ``2 <= Ntilde <= N``."""
    for label, value in (("N", N), ("Ntilde", Ntilde)):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(label, f"expected an integer, got {value!r}")
    assert isinstance(N, int) and isinstance(Ntilde, int)
    if N < 2:
        raise ConfigError("N", f"HC-MPC needs N >= 2, got N = {N}")
    if Ntilde < 2:
        raise ConfigError("Ntilde", f"HC-MPC needs Ntilde >= 2, got Ntilde = {Ntilde}")
    if Ntilde > N:
        raise ConfigError(
            "Ntilde", f"Ntilde = {Ntilde} exceeds N = {N}; choose 2 <= Ntilde <= N"
        )
