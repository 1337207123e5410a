"""What a certification checkpoint may hand back: the schema and witnesses of a unit record.

:func:`~hcmpc.certificates.evidence.global_.execute` reuses a finished unit of the
checkpoint only when its record's keyed digest verifies
(:mod:`hcmpc.execution.digests`) and :class:`UnitRecordCheck` accepts it:

- **schema**: a unit of this certification (its key among the units of the
  context), status ``done``, counts non-negative integers, every ratio and side
  of the unit's group present and no other, each bound a finite float, the
  ``proven`` flag a bool, the witness ``None`` or ``nx`` finite floats;
- **witness**: every proven side has a witness state inside the unit's part of
  ``X1``, away from the origin, at which the QP solvers give the ratio
  (:class:`~hcmpc.certificates.evidence.decomposition.Decomposition`) within the
  bound (``1e-9`` relative) and within the tolerance of it. A proven bound
  without such a witness (a null witness, the origin, a state the QPs cannot
  solve) is not taken on trust: the unit is computed again.

A refused record is named in one warning by :meth:`hcmpc.execution.store.Store.load`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hcmpc.certificates.bounds.units import DONE, UnitContext
from hcmpc.certificates.formulas.ratios import Ratio, sides

#: relative slack of a bound against the ratio re-evaluated at its witness
#: (as :func:`~hcmpc.certificates.evidence.global_._check_witnesses`)
ROUNDOFF = 1e-9
_COUNTS = ("cells", "pieces", "slivers", "simplices")


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _unbounded(value: Any) -> bool:
    """An unbounded side as :mod:`~hcmpc.certificates.bounds.units` writes it (``"inf"``)."""
    return value in ("inf", "-inf")


def _state(value: Any, nx: int) -> bool:
    return isinstance(value, list) and len(value) == nx and all(_real(v) for v in value)


class UnitRecordCheck:
    """``check(record)``: why a checkpoint's unit record of ``ctx`` must not be reused, or None.

    Parameters
    ----------
    ctx : UnitContext
        The certification the records must belong to.
    ratios : dict of Ratio, optional
        The ratios by name, for the witness re-evaluation; without them every
        proven side is refused (nothing to check its witness with).
    """

    def __init__(self, ctx: UnitContext, ratios: dict[str, Ratio] | None) -> None:
        self.ctx = ctx
        self.ratios = ratios or {}
        self._mpc = None

    def __call__(self, record: dict[str, Any]) -> str | None:
        unit = self.ctx.unit_of(record.get("key"))
        if unit is None:
            return "not a work unit of this certification"
        if record.get("status") != DONE:
            return f"status {record.get('status')!r} is not {DONE!r}"
        bad = [k for k in _COUNTS if not _count(record.get(k))]
        if bad or not (_real(record.get("elapsed")) and record["elapsed"] >= 0.0):
            return f"{(bad or ['elapsed'])[0]} is not a non-negative number"
        if not isinstance(record.get("reason"), str):
            return "reason is not a string"
        nx = self.ctx.problem.nx
        if record.get("state") is not None and not _state(record["state"], nx):
            return f"state is not {nx} finite numbers"
        names = self.ctx.groups[unit.group][1]
        got = record.get("sides")
        if not isinstance(got, dict) or set(got) != set(names):
            return f"its ratios are not those of its group ({', '.join(names)})"
        for name in names:
            by = got[name]
            if not isinstance(by, dict) or set(by) != set(sides(name)):
                return f"{name}: its sides are not {', '.join(sides(name))}"
            for direction, side in by.items():
                why = self._side(unit.part, name, direction, side)
                if why:
                    return f"{name} {direction}: {why}"
        return None

    def _side(self, part: int, name: str, direction: str, side: Any) -> str | None:
        nx = self.ctx.problem.nx
        if not (isinstance(side, list) and len(side) == 5):
            return "not [value, witness value, witness state, proven, simplices]"
        value, attained, state, proven, simplices = side
        if not (isinstance(proven, bool) and _count(simplices)):
            return "proven is not a bool or simplices not a count"
        # an unproven side may be unbounded (a budget that ran out); a proven one never is
        if not ((_real(value) or (not proven and _unbounded(value)))
                and (_real(attained) or _unbounded(attained))):
            return "a bound is not a finite number"
        if state is not None and not _state(state, nx):
            return f"the witness state is not {nx} finite numbers"
        if not proven:
            return None  # an unproven side certifies nothing
        return self._witness(part, name, direction, float(value), state)

    def _witness(self, part: int, name: str, direction: str, value: float,
                 state: list[float] | None) -> str | None:
        """Why the proven bound ``value`` is not consistent with its witness, or None."""
        if state is None:
            return "a proven bound without a witness state"
        x = np.asarray(state, dtype=float)
        H, h = self.ctx.parts[part]
        if not np.all(H @ x <= h + ROUNDOFF * (1.0 + np.abs(h))):
            return "the witness state lies outside its part of X1"
        if not np.any(x != 0.0):
            return "the witness is the origin, where the ratio cannot be checked"
        ratio = self.ratios.get(name)
        if ratio is None:
            return "no ratio to check the witness with"
        pair = self._decomposition(x).ratio(ratio)
        if pair is None or not pair[1] > 0.0:
            return "the QPs give no ratio at the witness state"
        seen = pair[0] / pair[1]
        worse = seen - value if direction == "sup" else value - seen
        scale = ROUNDOFF * (1.0 + abs(value))
        if worse > scale:
            return f"the ratio at the witness, {seen:.12g}, lies beyond the bound {value:.12g}"
        if -worse > self.ctx.tolerance + scale:
            return (f"the ratio at the witness, {seen:.12g}, is {-worse:.3g} from the bound "
                    f"{value:.12g} (tolerance {self.ctx.tolerance:g})")
        return None

    def _decomposition(self, x: np.ndarray):  # noqa: ANN202 (a lazy import)
        from hcmpc.certificates.evidence.decomposition import Decomposition
        from hcmpc.controller import HCMPC

        if self._mpc is None:
            self._mpc = HCMPC(self.ctx.problem)
        return Decomposition(self._mpc, x)
