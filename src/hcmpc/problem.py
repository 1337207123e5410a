"""Frozen, validated problem descriptions.

:class:`OptimalControlProblem` is one finite-horizon problem (dynamics, stage
cost, input set, constraint schedule). :class:`HCMPCProblem` is the family the
paper studies: the HC-MPC problem eq:VN_Ntilde for ``(N, Ntilde)`` together
with every auxiliary problem its certificates read (UC-MPC eq:VN for any
horizon, and ``V_Ntilde^Ntilde``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.limits import check_horizon
from hcmpc.models.costs import QuadraticCost, StageCost
from hcmpc.models.dynamics import Dynamics, LinearDynamics, is_statespace
from hcmpc.sets.base import AffineRows, Constraint
from hcmpc.sets.nonlinear import Intersection
from hcmpc.sets.polyhedral import Box, Polytope, polytope_contains
from hcmpc.sets.schedule import ConstraintSchedule, check_hc_horizons, hc_schedule, uc_schedule
from hcmpc.sets.soft import HARD, SoftSet

if TYPE_CHECKING:
    from hcmpc.tracking import Coordinates


def as_dynamics(value: object, field_name: str = "dynamics") -> Dynamics:
    """``value`` as :class:`~hcmpc.models.Dynamics`; a discrete-time python-control
    ``StateSpace`` becomes :class:`~hcmpc.models.LinearDynamics` (its sample time kept)."""
    if isinstance(value, Dynamics):
        return value
    if is_statespace(value):
        try:
            return LinearDynamics.from_statespace(value)
        except ConfigError as err:
            if "continuous-time" in err.message:
                raise ConfigError(field_name, "a continuous-time StateSpace needs an explicit "
                                  "discretisation: dynamics=LinearDynamics.from_statespace(sys, "
                                  "dt=0.1, method='zoh')") from None
            raise err.renamed(field_name) from None
    raise ConfigError(field_name, "expected a Dynamics object (LinearDynamics, NonlinearDynamics, "
                      f"ContinuousDynamics) or a control.StateSpace, got {type(value).__name__}")


def _check_input_set(inputs: Box | Polytope, nu: int) -> None:
    if not isinstance(inputs, (Box, Polytope)):
        raise ConfigError("inputs", f"expected a Box or Polytope, got {type(inputs).__name__}")
    if inputs.dim != nu:
        raise ConfigError("inputs", f"expected bounds for {nu} inputs, got {inputs.dim}")
    if isinstance(inputs, Box) and not inputs.is_bounded:
        raise ConfigError("inputs", "U must be compact (Section II): give finite lower and upper bounds")
    if isinstance(inputs, Polytope) and not inputs.is_bounded():
        raise ConfigError("inputs", "U must be compact (Section II): the polytope is unbounded")
    if not inputs.contains(np.zeros(nu)):
        raise ConfigError("inputs", "0 must lie in U (Section II); the given set excludes u = 0")


@dataclass(frozen=True, eq=False)
class OptimalControlProblem:
    """One finite-horizon problem ``min sum_{n<N} l(x_n, u_n)`` (no terminal cost).

    Parameters
    ----------
    dynamics : Dynamics or control.StateSpace
        The model (a discrete-time ``StateSpace`` is converted).
    cost : StageCost
    inputs : Box or Polytope
        The input set ``U`` (compact, containing 0).
    schedule : ConstraintSchedule
        Which constraint holds on which predicted state.
    name : str
        Label used in messages (``"HC(N=5, Ntilde=3)"``).
    """

    dynamics: Dynamics
    cost: StageCost
    inputs: Box | Polytope
    schedule: ConstraintSchedule
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "dynamics", as_dynamics(self.dynamics))
        nx, nu = self.dynamics.nx, self.dynamics.nu
        if (self.cost.nx, self.cost.nu) != (nx, nu):
            raise ConfigError(
                "cost",
                f"cost is for (nx, nu) = ({self.cost.nx}, {self.cost.nu}) but the model has "
                f"({nx}, {nu}); Q must be {nx}x{nx} and R {nu}x{nu}",
            )
        _check_input_set(self.inputs, nu)
        built_in = self.schedule.name.startswith(("HC(", "UC("))  # else a [[schedule]]
        check_horizon(self.N, nx, nu, dense=self.is_linear_quadratic,
                      field="N" if built_in else "schedule")
        for seg in self.schedule.segments:
            if seg.constraint is not None and seg.constraint.dim != nx:
                raise ConfigError(
                    f"sets.{seg.label or 'segment'}",
                    f"constrains {seg.constraint.dim} states but the model has {nx}",
                )
        if not self.name:
            object.__setattr__(self, "name", self.schedule.name or f"OCP(N={self.N})")

    @property
    def N(self) -> int:
        return self.schedule.horizon

    @property
    def nx(self) -> int:
        return self.dynamics.nx

    @property
    def nu(self) -> int:
        return self.dynamics.nu

    @property
    def first_constraint(self) -> Constraint | None:
        """Constraint on the first predicted state (checked on closed-loop states)."""
        return self.schedule.constraint_at(1)

    @property
    def is_linear_quadratic(self) -> bool:
        """Linear dynamics, quadratic cost and affine constraints: a QP."""
        return (
            isinstance(self.dynamics, LinearDynamics)
            and isinstance(self.cost, QuadraticCost)
            and self.schedule.is_affine
        )

    @property
    def is_soft(self) -> bool:
        """Whether some set of the schedule is soft (:mod:`hcmpc.sets.soft`)."""
        return self.schedule.is_soft

    def hardened(self) -> OptimalControlProblem:
        """The hard problem this soft one relaxes (``self`` when nothing is soft)."""
        if not self.is_soft:
            return self
        if "_hardened" not in self.__dict__:  # built once: checks are cached per problem
            self.__dict__["_hardened"] = OptimalControlProblem(
                self.dynamics, self.cost, self.inputs, self.schedule.hardened(), self.name)
        return self.__dict__["_hardened"]

    def relaxed(self) -> OptimalControlProblem:
        """The problem without the soft sets' rows (a soft solution satisfies it exactly)."""
        if not self.is_soft:
            return self
        if "_relaxed" not in self.__dict__:
            self.__dict__["_relaxed"] = OptimalControlProblem(
                self.dynamics, self.cost, self.inputs, self.schedule.relaxed(), self.name)
        return self.__dict__["_relaxed"]


def _polyhedral_outer(constraint: Constraint | None) -> tuple[Box | Polytope | None, bool]:
    """A polyhedron containing the single-state set of ``constraint``, and whether it is exact.

    Linking parts (CBF conditions) do not restrict a single state, so an
    intersection of polyhedra and CBF conditions is exactly its polyhedral
    part; other nonlinear parts make the polyhedron only an outer bound.
    """
    if isinstance(constraint, (Box, Polytope)):
        return constraint, True
    if isinstance(constraint, Intersection):
        poly = [p for p in constraint.parts if isinstance(p, (Box, Polytope))]
        exact = all(isinstance(p, (Box, Polytope)) or p.links_previous for p in constraint.parts)
        if not poly:
            return None, False
        if len(poly) == 1:
            return poly[0], exact
        rows = AffineRows.stack([p.affine_rows() for p in poly], constraint.dim)
        return Polytope(rows.E, rows.e, name=constraint.name), exact
    return None, False


@dataclass(frozen=True, eq=False)
class HCMPCProblem:
    """The HC-MPC family of eq:VN_Ntilde and its auxiliary problems.

    Parameters
    ----------
    dynamics : Dynamics or control.StateSpace
        The model; a discrete-time python-control ``StateSpace`` is converted
        by :meth:`~hcmpc.models.LinearDynamics.from_statespace`.
    cost : StageCost
    inputs : Box or Polytope
        Input set ``U``.
    X1 : Constraint
        Near-term (control-invariant) set on ``x_1 .. x_{N-Ntilde+1}``.
    X2 : Constraint or None
        Tail set on ``x_{N-Ntilde+2} .. x_N``; ``None`` means the tail is only
        restricted to the domain ``D`` (the a posteriori examples).
    N, Ntilde : int
        Horizons with ``N >= 2`` and ``2 <= Ntilde <= N``.
    check_inclusion : bool
        Verify ``0 in X1`` and ``X1 ⊆ X2`` (LPs, for polyhedral sets).
    soft_X1, soft_X2 : SoftSet
        Soften ``X1`` or ``X2`` with an L1 exact penalty (``SoftSet(soft=True,
        penalty=1e4)``, :mod:`hcmpc.sets.soft`; the ``soft``/``penalty`` keys of
        ``[sets.X1]`` and ``[sets.X2]``); hard by default. Every problem of the family
        (eq:VN_Ntilde, eq:VN, the tail) softens the same sets.
    coordinates : Coordinates, optional
        How the problem's states and inputs relate to the true ones (a setpoint,
        an input-rate augmentation: :mod:`hcmpc.tracking`, which builds such
        problems); ``None``: the model's own coordinates.
    """

    dynamics: Dynamics
    cost: StageCost
    inputs: Box | Polytope
    X1: Constraint
    X2: Constraint | None
    N: int
    Ntilde: int
    check_inclusion: bool = True
    soft_X1: SoftSet = HARD
    soft_X2: SoftSet = HARD
    coordinates: Coordinates | None = None
    inclusion_checked: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dynamics", as_dynamics(self.dynamics))
        check_hc_horizons(self.N, self.Ntilde)
        nx = self.dynamics.nx
        for label, s in (("X1", self.X1), ("X2", self.X2)):
            if s is not None and s.dim != nx:
                raise ConfigError(label, f"constrains {s.dim} states but the model has {nx}")
        if self.X1 is None:
            raise ConfigError("X1", "HC-MPC needs a near-term set X1")
        for label in ("soft_X1", "soft_X2"):
            if not isinstance(getattr(self, label), SoftSet):
                raise ConfigError(label, "expected a SoftSet (SoftSet(soft=True, penalty=...)), "
                                  f"got {type(getattr(self, label)).__name__}")
        if self.check_inclusion:
            if not self.X1.contains(np.zeros(nx)):
                raise ConfigError("X1", "0 must lie in X1 (Section II); the origin violates X1")
            inner, inner_exact = _polyhedral_outer(self.X1)
            outer, outer_exact = _polyhedral_outer(self.X2)
            if inner is not None and outer is not None and outer_exact:
                ok, why = polytope_contains(inner, outer)
                if ok:
                    object.__setattr__(self, "inclusion_checked", True)
                elif inner_exact:
                    raise ConfigError("X1", f"X1 must lie inside X2 (Section II): {why}")
        # validates dynamics/cost/inputs consistency once
        self.hc()

    def with_horizons(self, N: int, Ntilde: int) -> HCMPCProblem:
        """Same family with other horizons (inclusion checks are not repeated)."""
        return HCMPCProblem(
            self.dynamics, self.cost, self.inputs, self.X1, self.X2, N, Ntilde,
            check_inclusion=False, soft_X1=self.soft_X1, soft_X2=self.soft_X2,
            coordinates=self.coordinates,
        )

    def _ocp(self, schedule: ConstraintSchedule) -> OptimalControlProblem:
        return OptimalControlProblem(self.dynamics, self.cost, self.inputs, schedule)

    def hc(self, N: int | None = None, Ntilde: int | None = None) -> OptimalControlProblem:
        """HC-MPC problem eq:VN_Ntilde (default: this family's ``(N, Ntilde)``)."""
        N = self.N if N is None else N
        Ntilde = self.Ntilde if Ntilde is None else Ntilde
        return self._ocp(hc_schedule(self.X1, self.X2, N, Ntilde,
                                     (self.soft_X1.weight, self.soft_X2.weight)))

    def uc(self, M: int) -> OptimalControlProblem:
        """UC-MPC problem eq:VN with horizon ``M`` (``V_M``)."""
        return self._ocp(uc_schedule(self.X2, M, self.soft_X2.weight))

    def tail(self) -> OptimalControlProblem:
        """``V_Ntilde^Ntilde``: eq:VN_Ntilde with horizon ``Ntilde`` (only ``x_1`` in X1)."""
        return self.hc(self.Ntilde, self.Ntilde)

    @property
    def nx(self) -> int:
        return self.dynamics.nx

    @property
    def nu(self) -> int:
        return self.dynamics.nu

    @property
    def is_soft(self) -> bool:
        """Whether ``X1`` or ``X2`` is soft."""
        return self.soft_X1.soft or (self.soft_X2.soft and self.X2 is not None)

    @property
    def first_constraint(self) -> Constraint:
        """``X1``: the set every closed-loop state must satisfy."""
        return self.X1
