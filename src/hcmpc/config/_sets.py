"""``[sets.NAME]`` tables -> constraint objects of :mod:`hcmpc.sets`.

A set is a table whose ``kind`` is one of :data:`SET_KINDS` (inferred from
its keys when omitted: ``lower``/``upper`` -> box, ``H``/``h`` -> polytope,
``parts`` -> intersection), or a string naming another set of ``[sets]``
(``X2 = "velocity"``) or ``"domain"`` (no constraint). Every set is built once
per name, so two references give the same object.

``kind = "invariant"`` with ``within = "NAME"`` computes the maximal control
invariant subset of the polyhedral set ``NAME`` for the linear model and the
inputs of the file (:func:`hcmpc.sets.invariant.control_invariant_set`, cached
by content hash); the set built is an
:class:`~hcmpc.sets.invariant.InvariantPolytope` whose ``result`` reports the
facets, iterations and volume.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.config import schema
from hcmpc.config._fields import Table, describe, did_you_mean, join
from hcmpc.config._imports import import_callable
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.models import Dynamics
from hcmpc.sets import (
    Box,
    CBFConstraint,
    Constraint,
    Intersection,
    KeepOutBall,
    NonlinearConstraint,
    NormBound,
    Polytope,
)
from hcmpc.sets.soft import HARD, SoftSet
from hcmpc.sets.invariant import (
    InvariantPolytope,
    InvariantSetOptions,
    control_invariant_set,
)

logger = logging.getLogger(__name__)

#: the name that means "no constraint" (the domain D of the a posteriori examples)
DOMAIN = "domain"

#: kind -> keys allowed next to ``kind`` (declared in :mod:`hcmpc.config.schema`)
SET_KINDS: dict[str, tuple[str, ...]] = schema.SET_KINDS

_ALL_SET_KEYS = sorted({"kind", *(k for keys in SET_KINDS.values() for k in keys)})
#: the keys of :class:`~hcmpc.sets.soft.SoftSet` (read by the builder, not by a kind)
_SOFT_KEYS = SoftSet.toml_keys()


def _infer_kind(table: Table) -> str:
    has_box = "lower" in table or "upper" in table
    has_poly = "H" in table or "h" in table
    if has_box and has_poly:
        raise ConfigError(
            table.path, "give either lower/upper (a box) or H/h (a polytope), not both; to "
            "intersect them use parts = [...]",
        )
    if has_box:
        return "box"
    if has_poly:
        return "polytope"
    if "parts" in table:
        return "intersection"
    if "within" in table:
        return "invariant"
    table.check_keys(_ALL_SET_KEYS)
    raise ConfigError(
        table.path,
        "cannot tell which set this is: give kind = one of "
        f"{', '.join(repr(k) for k in SET_KINDS)}, or lower/upper (box), H/h (polytope), "
        "parts (intersection), within (invariant)",
    )


def polytope_checked(H: np.ndarray, h: np.ndarray, path: str) -> Polytope:
    """A :class:`Polytope` that is rejected when empty (one LP)."""
    poly = Polytope(H, h, name=path)
    if poly.is_empty():
        raise ConfigError(path, "the polytope {x : H x <= h} is empty; no state satisfies all rows")
    return poly


class SetBuilder:
    """Builds the sets of one configuration, resolving names and references.

    Parameters
    ----------
    sets : Table or None
        The ``[sets]`` table.
    nx : int
        State dimension every set must have.
    predefined : mapping
        Sets supplied by a built-in model (``X1``, ``X2``), used when ``[sets]``
        does not define that name.
    base_dir : Path, optional
        Directory searched first for ``"module:function"`` references.
    dynamics, inputs : optional
        The model and ``U``, needed by ``kind = "invariant"`` sets.
    cache : bool
        Whether ``kind = "invariant"`` sets use hcmpc's private cache.
    """

    def __init__(self, sets: Table | None, nx: int,
                 predefined: Mapping[str, Constraint | None] | None = None,
                 base_dir: Path | None = None, *, dynamics: Dynamics | None = None,
                 inputs: Constraint | None = None, cache: bool = True) -> None:
        self.sets = sets
        self.nx = nx
        self.dynamics = dynamics
        self.inputs = inputs
        self.cache = cache
        self.predefined = dict(predefined or {})
        self.base_dir = base_dir
        self._built: dict[str, Constraint | None] = {}
        self._soft: dict[str, SoftSet] = {}
        self._active: list[str] = []
        if sets is not None and DOMAIN in sets:
            raise ConfigError(join(sets.path, DOMAIN), f"{DOMAIN!r} is reserved (it means no constraint)")

    def defines(self, name: str) -> bool:
        return (self.sets is not None and name in self.sets) or name in self.predefined

    def names(self) -> list[str]:
        own = list(self.sets.data) if self.sets is not None else []
        return sorted({*own, *self.predefined})

    def named(self, name: str, field: str) -> Constraint | None:
        """The set called ``name`` (``"domain"``: ``None``)."""
        if name == DOMAIN:
            return None
        if name in self._built:
            return self._built[name]
        if self.sets is not None and name in self.sets and not self._softens_predefined(name):
            if name in self._active:
                chain = " -> ".join([*self._active[self._active.index(name):], name])
                raise ConfigError(field, f"sets refer to each other in a cycle: {chain}")
            self._active.append(name)
            try:
                built = self.build(self.sets.data[name], join("sets", name))
            finally:
                self._active.pop()
        elif name in self.predefined:
            built = self.predefined[name]
            if self.sets is not None and name in self.sets:  # [sets.X1] soft = true only
                self._soft[join("sets", name)] = self._softness(
                    Table(self.sets.data[name], join("sets", name)))
        else:
            known = self.names()
            raise ConfigError(
                field,
                f"no set named {name!r}{did_you_mean(name, [*known, DOMAIN])}; defined sets: "
                f"{', '.join(known) if known else 'none'} (or {DOMAIN!r} for no constraint)",
            )
        self._built[name] = built
        return built

    def build(self, value: Any, path: str) -> Constraint | None:
        """Build one set description found at ``path``."""
        if isinstance(value, str):
            return self.named(value, path)
        table = Table(value, path)
        if "kind" in table:
            kind = table.string("kind", choices=list(SET_KINDS))
        else:
            kind = _infer_kind(table)
        table.check_keys(("kind", *SET_KINDS[kind]))
        self._soft[path] = self._softness(table)
        method = getattr(self, "_" + kind.replace("-", "_"))
        return method(table)

    def _softens_predefined(self, name: str) -> bool:
        """A ``[sets.NAME]`` table of soft keys only, for a set the built-in model defines."""
        raw = self.sets.data.get(name) if self.sets is not None else None
        return name in self.predefined and isinstance(raw, dict) and bool(raw) \
            and set(raw) <= set(_SOFT_KEYS)

    def _softness(self, table: Table) -> SoftSet:
        """The ``soft``/``penalty`` keys of a set table (:class:`~hcmpc.sets.soft.SoftSet`)."""
        given = {k: table.raw(k) for k in _SOFT_KEYS if k in table}
        if not given:
            return HARD
        if table.path.count(".") != 1 or not table.path.startswith("sets."):
            key = next(iter(given))
            raise ConfigError(table.field(key), "soft and penalty belong to a whole set "
                              "([sets.NAME]), not to a part of one")
        soft = SoftSet.from_table(given, table.path)
        if "penalty" in given and not soft.soft:
            raise ConfigError(table.field("penalty"), "only a soft set has a penalty; add "
                              "soft = true or remove penalty")
        return soft

    def soft_of(self, name: str) -> SoftSet:
        """Whether the set called ``name`` is soft (a reference ``X2 = "velocity"`` follows the
        set it names); built sets only."""
        seen: set[str] = set()
        while self.sets is not None and isinstance(self.sets.data.get(name), str) \
                and name not in seen:
            seen.add(name)
            name = self.sets.data[name]
        return self._soft.get(join("sets", name), HARD)

    # -- one builder per kind -------------------------------------------------
    def _domain(self, table: Table) -> None:
        return None

    def _box(self, t: Table) -> Box:
        what = f" (one bound per state, nx = {self.nx}; use inf/-inf for no bound)"
        lower = t.vector("lower", size=self.nx, allow_inf=True, what=what)
        upper = t.vector("upper", size=self.nx, allow_inf=True, what=what)
        return Box(lower, upper, name=t.path)

    def _polytope(self, t: Table) -> Polytope:
        H = t.matrix("H", cols=self.nx, what=f" (one column per state, nx = {self.nx})")
        h = t.vector("h", size=H.shape[0], what=" (one per row of H)")
        return polytope_checked(H, h, t.path)

    def _intersection(self, t: Table) -> Intersection:
        parts_raw = t.raw("parts")
        if not isinstance(parts_raw, list) or not parts_raw:
            raise ConfigError(
                t.field("parts"),
                "expected a non-empty array of set names or set tables, got "
                f"{describe(parts_raw)}",
            )
        parts: list[Constraint] = []
        for i, item in enumerate(parts_raw):
            part_path = join(t.field("parts"), i)
            part = self.build(item, part_path)
            if part is None:
                raise ConfigError(part_path, f"{DOMAIN!r} cannot be part of an intersection")
            parts.append(part)
        return Intersection(tuple(parts), name=t.path)

    def _cbf(self, t: Table) -> CBFConstraint:
        gamma = t.number("gamma", gt=0.0, le=1.0)
        if "h" in t:
            if "a" in t or "b" in t:
                raise ConfigError(t.path, "give either the affine barrier (a, b) or h, not both")
            h = import_callable(t.field("h"), t.raw("h"), self.base_dir)
            cbf = CBFConstraint(gamma=gamma, h=h, dim=self.nx, name=t.path)
            _check_barrier(cbf, self.nx, t.field("h"))
            return cbf
        a = t.matrix("a", cols=self.nx, what=f" (h(x) = a x + b, one column per state, nx = {self.nx})")
        b = t.vector("b", default=np.zeros(a.shape[0]), size=a.shape[0], what=" (one per row of a)")
        return CBFConstraint(gamma=gamma, a=a, b=b, name=t.path)

    def _keep_out(self, t: Table) -> KeepOutBall:
        center = t.vector("center")
        k = center.size
        if "C" in t:
            C = t.matrix("C", rows=k, cols=self.nx, what=" (rows: entries of center, columns: nx)")
        else:
            if k > self.nx:
                raise ConfigError(t.field("center"), f"expected at most nx = {self.nx} entries, got {k}")
            C = np.eye(k, self.nx)
        radius = t.number("radius", ge=0.0)
        margin = t.number("margin", default=0.0, ge=0.0)
        return KeepOutBall(C, center, radius, margin, name=t.path)

    def _norm_bound(self, t: Table) -> NormBound:
        C = t.matrix("C", default=np.eye(self.nx), cols=self.nx, what=f" (nx = {self.nx} columns)")
        radius = t.number("radius", gt=0.0)
        return NormBound(C, radius, name=t.path)

    def _nonlinear(self, t: Table) -> NonlinearConstraint:
        g = import_callable(t.field("g"), t.raw("g"), self.base_dir)
        # NonlinearConstraint uses its name as a CasADi function name, which may not
        # contain dots or brackets: "sets.X1.parts[0]" -> "sets_X1_parts_0"
        return NonlinearConstraint(g, self.nx, name=re.sub(r"[^A-Za-z0-9]+", "_", t.path).strip("_"))


    def _invariant(self, t: Table) -> InvariantPolytope:
        within_raw = t.raw("within")
        if not isinstance(within_raw, str):
            raise ConfigError(t.field("within"), "expected the name of a set of [sets] (the "
                              f"candidate X), got {describe(within_raw)}")
        X = self.build(within_raw, t.field("within"))
        if X is None:
            raise ConfigError(t.field("within"), f"{DOMAIN!r} is unbounded; name a bounded "
                              "polyhedral set (a box or polytope) to compute the invariant set in")
        if self.dynamics is None or self.inputs is None:
            raise ConfigError(t.path, "kind = 'invariant' needs the model and [inputs] of the file")
        options = InvariantSetOptions.from_mapping(
            {k: t.raw(k) for k in InvariantSetOptions.names() if k in t}, t.path)
        try:
            result = control_invariant_set(self.dynamics, X, self.inputs, options, cache=self.cache)
        except ConfigError as err:
            where = {"within": t.field("within"), "inputs": "inputs"}.get(err.field, t.path)
            message = str(err).removeprefix(f"{err.field}: ")
            raise ConfigError(where, f"kind = 'invariant': {message}") from err
        except HCMPCError as err:
            raise ConfigError(t.path, f"cannot compute the control invariant subset of "
                              f"{within_raw!r}: {err}") from err
        logger.info("%s: control invariant subset of %s: %s", t.path, within_raw, result.summary(),
                    extra={"notice": True})
        return result.polytope(name=t.path)


def _check_barrier(cbf: CBFConstraint, nx: int, field: str) -> None:
    """Trace a nonlinear barrier once so that a broken ``h`` fails at load time."""
    import casadi as ca

    x = ca.SX.sym("x", nx)
    try:
        out = ca.vertcat(cbf.barrier(x))
    except Exception as err:  # user code: report whatever it raised
        raise ConfigError(field, f"could not evaluate h on a symbolic state: {err}") from err
    if out.shape[1] != 1 or out.shape[0] < 1:
        raise ConfigError(field, f"h must return a column of barrier values, returned shape {out.shape}")
