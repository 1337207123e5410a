"""``[model]``, ``[cost]`` and ``[inputs]`` tables, and the closed loop's ``[plant]``,
``[disturbance]`` and ``[measurement]``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.config import schema
from hcmpc.config._fields import Table, describe, did_you_mean, fields_as
from hcmpc.config._imports import import_callable, is_reference
from hcmpc.config._sets import polytope_checked
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.models import (
    ContinuousDynamics,
    Dynamics,
    GeneralCost,
    LinearDynamics,
    NonlinearDynamics,
    QuadraticCost,
    StageCost,
)
from hcmpc.problem import HCMPCProblem
from hcmpc.sets import Box, Polytope
from hcmpc.settings.plant import DisturbanceSettings, MeasurementSettings

#: ``variant`` values of the built-in kinds
BUILTIN_VARIANTS = schema.BUILTIN_VARIANTS
#: built-in model kinds
BUILTIN_KINDS = tuple(BUILTIN_VARIANTS)
#: model kind -> the keys it accepts besides ``kind`` (declared in :mod:`hcmpc.config.schema`)
MODEL_KINDS = schema.MODEL_KINDS
#: keys of a user model ``kind = "package.module:function"``
USER_MODEL_KEYS = tuple(k for k in schema.keys("model:user") if k != "kind")
#: Python arguments of the model constructors (their errors are renamed to the TOML fields)
_MODEL_ARGS = ("A", "B", "f", "nx", "nu", "dt", "substeps")


def _model_fields(t: Table) -> dict[str, str]:
    """Python argument -> TOML field of the table read (``model.A``, or ``plant.A``)."""
    return {name: t.field(name) for name in _MODEL_ARGS}


@dataclass(frozen=True)
class ModelPart:
    """What ``[model]`` provides.

    Attributes
    ----------
    kind : str
    dynamics : Dynamics
    base : HCMPCProblem or None
        A complete problem supplied by a built-in or user model; ``[cost]``,
        ``[inputs]``, ``[sets]`` and ``[horizon]`` override its parts.
    x0 : ndarray or None
        The built-in model's initial state.
    state_names, input_names : tuple of str or None
        ``states`` and ``inputs`` (figure labels).
    """

    kind: str
    dynamics: Dynamics
    base: HCMPCProblem | None = None
    x0: np.ndarray | None = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None


def _names(t: Table, key: str, n: int) -> tuple[str, ...] | None:
    """``states``/``inputs``: ``n`` distinct strings, or None when not given."""
    if key not in t.data:
        return None
    raw = t.raw(key)
    if not (isinstance(raw, list) and all(isinstance(v, str) and v for v in raw)):
        raise ConfigError(t.field(key), f"expected an array of non-empty strings, got "
                                        f"{describe(raw)}")
    if len(raw) != n or len(set(raw)) != n:
        raise ConfigError(t.field(key), f"expected {n} distinct names (one per "
                                        f"{key[:-1]}), got {raw}")
    return tuple(raw)


def _named(t: Table, part: ModelPart) -> ModelPart:
    return dataclasses.replace(part, state_names=_names(t, "states", part.dynamics.nx),
                               input_names=_names(t, "inputs", part.dynamics.nu))


def parse_model(t: Table, base_dir: Path | None) -> ModelPart:
    """``[model]`` (or ``[plant]``, which takes the same keys): the dynamics and what else the
    kind provides; errors name the table's own fields."""
    kind = t.raw("kind")
    if not isinstance(kind, str):
        raise ConfigError(t.field("kind"), f"expected a string, got {describe(kind)}")
    if is_reference(kind):
        t.check_keys(("kind", *USER_MODEL_KEYS))
        return _user_model(t, kind, base_dir)
    if kind not in MODEL_KINDS:
        raise ConfigError(
            t.field("kind"),
            f"unknown model kind {kind!r}{did_you_mean(kind, MODEL_KINDS)}; expected one of "
            f"{', '.join(repr(k) for k in MODEL_KINDS)} or 'module:function' (a module file "
            "beside the config, see docs/trust-and-faults.md)",
        )
    t.check_keys(("kind", *MODEL_KINDS[kind]))
    if kind == "linear":
        A = t.matrix("A")
        n = A.shape[0]
        if A.shape != (n, n):
            raise ConfigError(t.field("A"), f"expected a square matrix, got shape {A.shape}")
        B = t.matrix("B", rows=n, what=f" (one row per state: A is {n}x{n})")
        dt = t.number("dt", default=None, gt=0.0)
        with fields_as(_model_fields(t)):
            return _named(t, ModelPart(kind, LinearDynamics(A, B, dt=dt)))
    if kind in ("nonlinear", "continuous"):
        f = import_callable(t.field("f"), t.raw("f"), base_dir)
        nx = t.integer("nx", minimum=1)
        nu = t.integer("nu", minimum=1)
        if kind == "nonlinear":
            dt = t.number("dt", default=None, gt=0.0)
            with fields_as(_model_fields(t)):
                return _named(t, ModelPart(kind, NonlinearDynamics(f, nx, nu, dt=dt)))
        dt = t.number("dt", gt=0.0)
        substeps = t.integer("substeps", default=1, minimum=1)
        with fields_as(_model_fields(t)):
            return _named(t, ModelPart(kind, ContinuousDynamics(f, nx, nu, dt, substeps)))
    return _builtin_model(t, kind)


def _builtin_model(t: Table, kind: str) -> ModelPart:
    from hcmpc.examples import EXAMPLES

    variant = t.string("variant", default="paper", choices=BUILTIN_VARIANTS[kind])
    module = EXAMPLES[kind]
    if variant == "speed-limit":
        base = module.speed_limit_variant()
    elif variant == "fully-constrained":
        base = module.fully_constrained()
    else:
        base = module.problem()
    return ModelPart(kind, base.dynamics, base, np.asarray(module.X0, dtype=float))


def _user_model(t: Table, kind: str, base_dir: Path | None) -> ModelPart:
    fun = import_callable(t.field("kind"), kind, base_dir)
    params_t = t.table("params")
    params = dict(params_t.data) if params_t is not None else {}
    try:
        out = fun(**params)
    except HCMPCError:
        raise
    except Exception as err:  # user code: report whatever it raised
        raise ConfigError(
            t.field("kind"), f"calling {kind}({', '.join(params)}) raised {type(err).__name__}: {err}"
        ) from err
    if isinstance(out, HCMPCProblem):
        return ModelPart(kind, out.dynamics, out)
    if isinstance(out, Dynamics):
        return ModelPart(kind, out)
    raise ConfigError(
        t.field("kind"),
        f"{kind} must return an HCMPCProblem or a Dynamics object (LinearDynamics, "
        f"NonlinearDynamics, ContinuousDynamics), returned {type(out).__name__}",
    )


def parse_cost(t: Table | None, nx: int, nu: int, base: StageCost | None,
               base_dir: Path | None) -> StageCost:
    """``[cost]``: ``Q``, ``R`` (matrices, or arrays read as diagonals) or ``l``."""
    if t is None:
        if base is None:
            raise ConfigError("cost", "missing required table [cost] (give Q and R)")
        return base
    t.check_keys(schema.keys("cost"))
    if "l" in t:
        if "Q" in t or "R" in t:
            raise ConfigError("cost.l", "give either Q and R or a general cost l, not both")
        with fields_as({"l": "cost.l"}):
            return GeneralCost(import_callable("cost.l", t.raw("l"), base_dir), nx, nu)
    quad = base if isinstance(base, QuadraticCost) else None
    weights = []
    for key, n, name in (("Q", nx, "nx"), ("R", nu, "nu")):
        if key not in t:
            if quad is None:
                raise ConfigError(t.field(key), f"missing required key {key!r} in [cost]")
            weights.append(getattr(quad, key))
            continue
        M = t.matrix(key, allow_vector=True)
        if M.ndim == 1:
            if M.size != n:
                raise ConfigError(
                    t.field(key), f"expected {n} diagonal entries ({name} = {n}), got {M.size}"
                )
            M = np.diag(M)
        elif M.shape != (n, n):
            raise ConfigError(t.field(key), f"expected shape ({n}, {n}) ({name} = {n}), got {M.shape}")
        weights.append(M)
    with fields_as({"Q": "cost.Q", "R": "cost.R"}):
        return QuadraticCost(weights[0], weights[1])


def parse_inputs(t: Table | None, nu: int, base: Box | Polytope | None) -> Box | Polytope:
    """``[inputs]``: a box (``lower``, ``upper``) or a polytope (``H``, ``h``)."""
    if t is None:
        if base is None:
            raise ConfigError("inputs", "missing required table [inputs] (give lower and upper)")
        return base
    kind = t.string("kind", default=None, choices=("box", "polytope"))
    if kind is None:
        kind = "polytope" if ("H" in t or "h" in t) else "box"
    t.check_keys(schema.keys(f"inputs:{kind}"))
    if kind == "box":
        what = f" (one bound per input, nu = {nu})"
        lower = t.vector("lower", size=nu, allow_inf=True, what=what)
        upper = t.vector("upper", size=nu, allow_inf=True, what=what)
        return Box(lower, upper, name="inputs")
    H = t.matrix("H", cols=nu, what=f" (one column per input, nu = {nu})")
    h = t.vector("h", size=H.shape[0], what=" (one per row of H)")
    return polytope_checked(H, h, "inputs")


def options_table(t: Table | None) -> dict[str, Any]:
    """``[solver.options]``: flat table of strings, numbers and booleans."""
    if t is None:
        return {}
    out: dict[str, Any] = {}
    for key, value in t.data.items():
        field = t.field(key)
        if isinstance(value, float):
            value = float(value)
            if not np.isfinite(value):
                raise ConfigError(field, f"expected a finite number, got {value}")
        elif not isinstance(value, (str, int, bool)):
            raise ConfigError(field, f"expected a string, number or boolean, got {describe(value)}")
        out[key] = value
    return out


def parse_plant(t: Table | None, model: Dynamics, base_dir: Path | None) -> Dynamics | None:
    """``[plant]``: a model table (the keys of ``[model]``) of the model's ``nx`` and ``nu``."""
    if t is None:
        return None
    plant = parse_model(t, base_dir).dynamics
    for name, got, want in (("nx", plant.nx, model.nx), ("nu", plant.nu, model.nu)):
        if got != want:
            key = ("A" if name == "nx" else "B") if "A" in t else name if name in t else "kind"
            raise ConfigError(t.field(key), f"the plant has {name} = {got} but the model "
                                            f"(the controller's) has {name} = {want}")
    return plant


def parse_noise(cls: type[DisturbanceSettings] | type[MeasurementSettings], t: Table | None,
                nx: int) -> DisturbanceSettings | MeasurementSettings:
    """``[disturbance]``/``[measurement]``: the fields of ``cls``, checked for ``nx`` states."""
    out = cls.from_table(None if t is None else t.data)
    with fields_as({name: f"{cls.TABLE}.{name}" for name in cls.names()}):
        return out.for_states(nx)
