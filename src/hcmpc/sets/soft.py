"""Soft state sets: an L1 exact penalty on the violation of ``X1`` or ``X2``, declared once.

A set marked soft (``[sets.X1] soft = true``, the flag ``--soft-X1``, or
``HCMPCProblem(..., soft_X1=SoftSet(soft=True))``) is relaxed by one slack ``s >= 0`` per constraint row and predicted state,
``g(x_{j-1}, x_j) <= s``, and the cost gains

.. math::

    \\rho \\sum_{j, i} \\Big(s_{j,i} + \\tfrac{c}{2} s_{j,i}^2\\Big),
    \\qquad c = 10^{-3},

(``c`` is :data:`SLACK_CURVATURE`), the exact penalty of Fletcher (*Practical
Methods of Optimization*, 12.3) with a small curvature that keeps the QP Hessian
positive definite (DAQP needs it).
The curvature does not change exactness: at ``s = 0`` the penalty's slope is
``rho``, so whenever ``rho`` exceeds the largest multiplier of the softened rows
of the hard problem (its dual norm) the soft problem has the hard solution,
``s = 0``. When the hard problem has no solution the soft one returns the least
(penalised) violation. Each solve checks the condition from its own
multipliers (:class:`~hcmpc.solution.PenaltyCheck`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.fields import Settings, setting

#: the penalty of a soft set when none is given: large against the multipliers of a problem
#: with weights and states of order one (they scale like ``|Q| |x|^2 / |x|``), small enough that
#: DAQP's and IPOPT's tolerances (1e-12 and 1e-10, relative) still resolve the stage costs
DEFAULT_PENALTY = 1e4
#: curvature of the slack cost relative to its slope: ``penalty * (s + SLACK_CURVATURE s^2 / 2)``
SLACK_CURVATURE = 1e-3
#: a softened row's multiplier counts as at the penalty above this fraction of it
DUAL_MARGIN = 1e-6
#: a slack (relative to ``1 + |x|``) below this is zero
SLACK_TOL = 1e-8


#: the commands whose flags soften X1 or X2 of the config
FLAG_COMMANDS = ("simulate", "certify", "sweep")


def _soft_field(name: str | None = None) -> Any:
    """The ``soft`` key (with the flag ``--soft-NAME`` for a set ``name``)."""
    flag = {"flag": f"--soft-{name}", "commands": FLAG_COMMANDS} if name else {"commands": ()}
    return setting(False, f"relax {name or 'this set'} with an L1 exact penalty (one slack per "
                   "row and predicted state)", **flag)


def _penalty_field(name: str | None = None) -> Any:
    """The ``penalty`` key (with the flag ``--penalty-NAME`` for a set ``name``)."""
    flag = {"flag": f"--penalty-{name}", "metavar": "P", "commands": FLAG_COMMANDS} if name \
        else {"commands": ()}
    return setting(DEFAULT_PENALTY, f"exact-penalty weight of {name or 'the'} slacks (must "
                   "exceed the largest multiplier of the softened rows)", gt=0.0, **flag)


@dataclass(frozen=True, kw_only=True)
class SoftSet(Settings):
    """Whether a state set is soft, and its exact-penalty weight (``[sets.NAME]`` keys).

    Attributes
    ----------
    soft : bool
        Relax this set with one slack ``s >= 0`` per constraint row and predicted state, and
        add ``penalty * (s + 1e-3 s^2 / 2)`` to the cost (an L1 exact penalty): the hard
        solution whenever one exists and the penalty exceeds the dual norm, else the least
        violation. Supported by the backends whose capabilities say ``soft_sets``.
    penalty : float > 0
        The exact-penalty weight. The default, 1e4, is large against the multipliers of a
        problem whose weights and states are of order one; every solve checks it against
        its own multipliers and says when it is not (a warning and
        ``Solution.penalty_check``). Scale it with ``|Q| |x|`` for other units.
    """

    TABLE = "sets.NAME"

    soft: bool = _soft_field()
    penalty: float = _penalty_field()

    @property
    def weight(self) -> float | None:
        """The penalty of a soft set, ``None`` for a hard one (what a schedule segment holds)."""
        return self.penalty if self.soft else None


#: a hard set
HARD = SoftSet()


def soft_flags(name: str) -> type[SoftSet]:
    """The :class:`SoftSet` keys of ``[sets.NAME]`` with their flags (``--soft-X1``,
    ``--penalty-X1``): the same declarations (:func:`_soft_field`, :func:`_penalty_field`)
    with the set's flag spelling."""
    cls = type(f"Soft{name}", (SoftSet,), {
        "__doc__": f"The soft keys of ``[sets.{name}]`` (:class:`SoftSet`) as flags.",
        "__annotations__": {"soft": bool, "penalty": float},
        "TABLE": f"sets.{name}", "soft": _soft_field(name), "penalty": _penalty_field(name),
    })
    return dataclass(frozen=True, kw_only=True)(cls)


#: the flags of the two sets of ``[horizon]`` (``hcmpc.settings.ALL`` registers them)
SOFT_FLAGS: tuple[type[SoftSet], ...] = (soft_flags("X1"), soft_flags("X2"))


def slack_cost(penalties: np.ndarray, slacks: np.ndarray) -> float:
    """``sum rho (s + c s^2 / 2)`` over the softened rows (:data:`SLACK_CURVATURE`)."""
    return float(np.sum(penalties * (slacks + 0.5 * SLACK_CURVATURE * slacks**2)))
