"""The TOML schema as data: every table, its keys, their types, defaults and meaning.

This module is the one place the configuration schema is declared. The loader
checks keys against it (:func:`keys`, :data:`MODEL_KINDS`, :data:`SET_KINDS`)
and the documentation's configuration reference is rendered from it
(:func:`hcmpc.config.reference.render_markdown`), so the two cannot drift.
The ``[certify]`` table is not listed here: it is
:class:`~hcmpc.settings.certify.CertifyOptions`, whose dataclass fields
and docstring are read directly. The keys of ``kind = "invariant"`` sets are the fields of
:class:`hcmpc.sets.options.InvariantSetOptions` besides ``within``.
"""

from __future__ import annotations

from dataclasses import dataclass

from hcmpc.config._docs import settings_rows
from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings
from hcmpc.settings import (DisturbanceSettings, HorizonSettings, MeasurementSettings,
                            SimulationSettings, SolverSettings)
from hcmpc.settings.target import InputRateSettings, SetpointSwitch, TargetSettings
from hcmpc.sets.options import InvariantSetOptions
from hcmpc.sets.soft import SoftSet
from hcmpc.backends import AUX_BACKEND_DEFAULT, BACKEND_DEFAULT, backends_with


def _names(**capabilities: bool) -> str:
    """The backends with these declared capabilities, as Markdown code."""
    return ", ".join(f"`{name}`" for name in backends_with(**capabilities))


__all__ = ["MODEL_KINDS", "SET_KINDS", "TABLES", "TOP_LEVEL_KEYS", "Key", "TableSpec", "keys",
           "table"]

#: how a value is written, for the reference
MATRIX = "matrix"
VECTOR = "array of numbers"
NUMBER = "number"
INTEGER = "integer"
STRING = "string"
STRINGS = "array of strings"
BOOLEAN = "boolean"
REFERENCE = '"module:function"'
TABLE = "table"
SET = "set (table or name)"


@dataclass(frozen=True)
class Key:
    """One key of a table.

    Attributes
    ----------
    name : str
        The TOML key.
    type : str
        How its value is written (``"matrix"``, ``"number"``, ...).
    help : str
        What it means (Markdown).
    default : str or None
        The default as the reference shows it; ``None`` for a required key.
    """

    name: str
    type: str
    help: str
    default: str | None = None

    @property
    def required(self) -> bool:
        return self.default is None


def _opt(name: str, type_: str, help_: str, default: str = "none") -> Key:
    return Key(name, type_, help_, default)


def _settings_spec(cls: type[Settings]) -> TableSpec:
    """A settings class's TOML table, from its field declarations (:mod:`hcmpc.fields`)."""
    keys = tuple(Key(name, kind, text, default) for name, _, kind, default, text in
                 settings_rows(cls))
    return TableSpec(cls.TABLE, f"[{cls.TABLE}]", (cls.__doc__ or "").strip().split("\n")[0], keys)


@dataclass(frozen=True)
class TableSpec:
    """A table (or one ``kind`` of a table) and its keys.

    Attributes
    ----------
    name : str
        Lookup name: the dotted table (``"simulation"``), with ``:kind`` for a
        variant (``"model:linear"``, ``"sets:box"``).
    title : str
        Heading of the reference (``[model] kind = "linear"``).
    help : str
        What the table is for (Markdown).
    keys : tuple of Key
    """

    name: str
    title: str
    help: str
    keys: tuple[Key, ...]

    def names(self) -> tuple[str, ...]:
        """The allowed key names."""
        return tuple(k.name for k in self.keys)


_DT = _opt("dt", NUMBER, "Sample time in seconds (time axes of results and figures; the model "
           "itself is in steps).")
_NAMES = (_opt("states", STRINGS, "Names of the states, one per state, for figures "
                "(default: `x[0]`, `x[1]`, ...)."),
          _opt("inputs", STRINGS, "Names of the inputs, one per input, for figures "
                "(default: `u[0]`, ...)."))
_NX = Key("nx", INTEGER, "Number of states (>= 1).")
_NU = Key("nu", INTEGER, "Number of inputs (>= 1).")
_KIND_MODEL = Key("kind", STRING, "Which model: `\"linear\"`, `\"nonlinear\"`, `\"continuous\"`, "
                  "a built-in (`\"scalar\"`, `\"double-integrator\"`, `\"quadrotor\"`) or "
                  "`\"module:function\"`.")
_VARIANT = {
    "scalar": ("paper",),
    "double-integrator": ("paper", "speed-limit"),
    "quadrotor": ("paper", "fully-constrained"),
}
_KIND_SET = _opt("kind", STRING, "Inferred from the keys when omitted (`lower`/`upper`: box, "
                 "`H`/`h`: polytope, `parts`: intersection, `within`: invariant).", "inferred")

TABLES: tuple[TableSpec, ...] = (
    TableSpec("", "top level", "The tables of one configuration file.", (
        _opt("description", STRING, "Free text, shown nowhere but kept with the config.", '""'),
        Key("model", TABLE, "The dynamics (required)."),
        _opt("cost", TABLE, "The stage cost (required unless a built-in or user model gives it).",
             "from the model"),
        _opt("inputs", TABLE, "The input set U (required unless the model gives it).",
             "from the model"),
        _opt("sets", TABLE, "Named state sets; `X1` (near-term) and `X2` (tail) are read by "
             "`[horizon]`.", "from the model"),
        _opt("horizon", TABLE, "`N` and `Ntilde` of the HC-MPC problem.", "from the model"),
        _opt("target", TABLE, "A setpoint: the steady state the closed loop regulates to "
             "(see *Setpoints*).", "the origin"),
        _opt("schedule", "array of tables", "Instead of `[horizon]`: a K-segment constraint "
             "schedule (`[[schedule]]`).", "none"),
        _opt("simulation", TABLE, "Closed-loop settings.", "defaults"),
        _opt("solver", TABLE, "Backend choice and options.", "defaults"),
        _opt("certify", TABLE, "Certificate settings (`hcmpc certify`).", "defaults"),
        _opt("plant", TABLE, "The system the closed loop simulates when it is not the model: "
             "the same keys as `[model]`, the model's `nx` and `nu` (see *Disturbances*).",
             "the model"),
        _opt("disturbance", TABLE, "Additive process disturbance on the plant.", "none"),
        _opt("measurement", TABLE, "Noise on the state the controller reads.", "exact"),
    )),
    TableSpec("model:linear", '[model] kind = "linear"', "`x+ = A x + B u`.", (
        _KIND_MODEL,
        Key("A", MATRIX, "State matrix, nx x nx (a number for nx = 1)."),
        Key("B", MATRIX, "Input matrix, nx x nu (a number for nx = nu = 1)."),
        _DT, *_NAMES,
    )),
    TableSpec("model:nonlinear", '[model] kind = "nonlinear"',
              "Discrete-time `x+ = f(x, u)`. `f` is called once with CasADi symbols "
              "(`casadi.SX` of sizes nx and nu): write it with `casadi` functions "
              "(`casadi.sin`, `casadi.vertcat`) or plain arithmetic, not numpy functions, and "
              "return nx values.", (
                  _KIND_MODEL,
                  Key("f", REFERENCE, "The function, in a module file beside the config "
                      "(see *Trust and faults*)."),
                  _NX, _NU, _DT, *_NAMES,
              )),
    TableSpec("model:continuous", '[model] kind = "continuous"',
              "Continuous-time `dx/dt = f(x, u)`, the input held over each sample and "
              "integrated with `substeps` RK4 steps. `f` is called with CasADi symbols, as for "
              "`\"nonlinear\"`.", (
                  _KIND_MODEL,
                  Key("f", REFERENCE, "The right-hand side, in a module file beside the config."),
                  _NX, _NU,
                  Key("dt", NUMBER, "Sample time in seconds (> 0)."),
                  _opt("substeps", INTEGER, "RK4 steps per sample (>= 1).", "1"), *_NAMES,
              )),
    *(TableSpec(f"model:{kind}", f'[model] kind = "{kind}"',
                f"The paper's {kind} example (`hcmpc.examples`): dynamics, cost, inputs, `X1`, "
                "`X2`, horizons and `x0`; any of those tables in the file overrides the "
                "built-in one.", (
                    _KIND_MODEL,
                    _opt("variant", STRING, "One of " + ", ".join(f"`\"{v}\"`" for v in variants)
                         + ".", '"paper"'),
                )) for kind, variants in _VARIANT.items()),
    TableSpec("model:user", '[model] kind = "module:function"',
              "A function in a module file beside the config, called with the keys of "
              "`[model.params]` as keyword arguments; it returns an `HCMPCProblem` (used like a "
              "built-in: the file's tables override its parts) or a `Dynamics` object (cost, "
              "inputs and sets then come from the file).", (
                  Key("kind", REFERENCE, "The function, e.g. `\"mymodel:build\"`."),
                  _opt("params", TABLE, "Keyword arguments of the function.", "{}"),
              )),
    TableSpec("cost", "[cost]", "The stage cost: quadratic `x' Q x + u' R u` (Assumption 1 needs "
              "it positive definite), or a general `l(x, u)`.", (
                  _opt("Q", MATRIX, "State weight, nx x nx, symmetric positive definite; a flat "
                       "array is a diagonal, a number a 1x1 matrix.", "from the model"),
                  _opt("R", MATRIX, "Input weight, nu x nu, as `Q`.", "from the model"),
                  _opt("l", REFERENCE, "A general stage cost `l(x, u)` (CasADi symbols, "
                       "`l(0, 0) = 0`), instead of `Q` and `R`.", "none"),
                  *(Key(name, kind, text, default) for name, _, kind, default, text
                    in settings_rows(InputRateSettings)),
              )),
    TableSpec("inputs:box", "[inputs] (box)", "The input set U: compact and containing 0.", (
        _opt("kind", STRING, '`"box"` or `"polytope"`.', "inferred"),
        Key("lower", VECTOR, "One lower bound per input (finite)."),
        Key("upper", VECTOR, "One upper bound per input (finite)."),
    )),
    TableSpec("inputs:polytope", "[inputs] (polytope)", "U = {u : H u <= h}, bounded, with 0 "
              "inside.", (
                  _opt("kind", STRING, '`"box"` or `"polytope"`.', "inferred"),
                  Key("H", MATRIX, "One row per inequality, nu columns."),
                  Key("h", VECTOR, "One entry per row of `H`."),
              )),
    TableSpec("sets:box", '[sets.NAME] kind = "box"', "A box of states. A set may also be a "
              "string naming another set (`X2 = \"velocity\"`) or `\"domain\"` (no "
              "constraint).", (
                  _KIND_SET,
                  Key("lower", VECTOR, "One bound per state; `-inf` for none."),
                  Key("upper", VECTOR, "One bound per state; `inf` for none."),
              )),
    TableSpec("sets:polytope", '[sets.NAME] kind = "polytope"', "`{x : H x <= h}` (not empty).", (
        _KIND_SET,
        Key("H", MATRIX, "One row per inequality, nx columns."),
        Key("h", VECTOR, "One entry per row of `H`."),
    )),
    TableSpec("sets:intersection", '[sets.NAME] kind = "intersection"', "All parts at once.", (
        _KIND_SET,
        Key("parts", "array", "Set names or set tables (`[[sets.X1.parts]]`)."),
    )),
    TableSpec("sets:cbf", '[sets.NAME] kind = "cbf"', "Discrete-time control barrier condition "
              "`h(x+) >= (1 - gamma) h(x)`, linking consecutive predicted states.", (
                  _KIND_SET,
                  Key("gamma", NUMBER, "Decay in (0, 1]."),
                  _opt("a", MATRIX, "Affine barrier `h(x) = a x + b`: one row per barrier, nx "
                       "columns.", "none"),
                  _opt("b", VECTOR, "Offsets of the affine barrier.", "zeros"),
                  _opt("h", REFERENCE, "A nonlinear barrier instead of `a`, `b`.", "none"),
              )),
    TableSpec("sets:keep-out", '[sets.NAME] kind = "keep-out"', "Outside a ball: "
              "`||C x - center|| >= radius + margin`.", (
                  _KIND_SET,
                  Key("center", VECTOR, "Centre of the ball."),
                  Key("radius", NUMBER, "Radius (>= 0)."),
                  _opt("margin", NUMBER, "Extra clearance (>= 0).", "0"),
                  _opt("C", MATRIX, "Selects the coordinates.", "the first len(center) states"),
              )),
    TableSpec("sets:norm-bound", '[sets.NAME] kind = "norm-bound"', "`||C x|| <= radius`.", (
        _KIND_SET,
        Key("radius", NUMBER, "Radius (> 0)."),
        _opt("C", MATRIX, "Selects the coordinates.", "identity"),
    )),
    TableSpec("sets:nonlinear", '[sets.NAME] kind = "nonlinear"', "`g(x) <= 0` (CasADi "
              "symbols).", (
                  _KIND_SET,
                  Key("g", REFERENCE, "The constraint function."),
              )),
    TableSpec("sets:invariant", '[sets.NAME] kind = "invariant"', "The maximal control invariant "
              "subset of another polyhedral set for the linear model and `[inputs]` of the file, "
              "computed at load time and cached (see *Invariant sets*).", (
                  _KIND_SET,
                  Key("within", STRING, "Name of the candidate set (a box or polytope)."),
                  *(Key(name, kind, text, default) for name, _, kind, default, text
                    in settings_rows(InvariantSetOptions)),
              )),
    TableSpec("sets:domain", '[sets.NAME] kind = "domain"', "No constraint (the domain D). "
              "`X2 = \"domain\"` leaves the tail unconstrained.", (_KIND_SET,)),
    TableSpec("schedule", "[[schedule]]", "Instead of `[horizon]`: the general "
              "multiple-constraint-horizon problem, segments in order over `x_1 .. x_N`.", (
                  Key("set", SET, "A set name, `\"domain\"` or an inline set table."),
                  Key("length", INTEGER, "Predicted states in this segment (>= 1)."),
                  _opt("label", STRING, "Name in messages.", "the set name"),
              )),
    *(_settings_spec(cls) for cls in (HorizonSettings, TargetSettings, SetpointSwitch,
                                      SimulationSettings, SolverSettings, DisturbanceSettings,
                                      MeasurementSettings)),
)

#: the keys every ``[sets.NAME]`` table takes besides its kind's: ``soft`` and ``penalty``
#: (:class:`~hcmpc.sets.soft.SoftSet`; not for ``"domain"``, which constrains nothing)
SOFT_KEYS: tuple[Key, ...] = tuple(Key(name, kind, text, default) for name, _, kind, default, text
                                   in settings_rows(SoftSet))
TABLES = tuple(TableSpec(spec.name, spec.title, spec.help, (*spec.keys, *SOFT_KEYS))
               if spec.name.startswith("sets:") and spec.name != "sets:domain" else spec
               for spec in TABLES)

_BY_NAME = {spec.name: spec for spec in TABLES}

#: keys of the document root
TOP_LEVEL_KEYS: tuple[str, ...] = _BY_NAME[""].names()
#: model kind -> keys allowed next to ``kind`` (a ``"module:function"`` kind: ``model:user``)
MODEL_KINDS: dict[str, tuple[str, ...]] = {
    spec.name.split(":", 1)[1]: tuple(k for k in spec.names() if k != "kind")
    for spec in TABLES if spec.name.startswith("model:") and spec.name != "model:user"
}
#: set kind -> keys allowed next to ``kind``
SET_KINDS: dict[str, tuple[str, ...]] = {
    spec.name.split(":", 1)[1]: tuple(k for k in spec.names() if k != "kind")
    for spec in TABLES if spec.name.startswith("sets:")
}
#: ``variant`` values of the built-in model kinds
BUILTIN_VARIANTS: dict[str, tuple[str, ...]] = dict(_VARIANT)


def table(name: str) -> TableSpec:
    """The table ``name`` (``"simulation"``, ``"model:linear"``, ``"sets:box"``)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ConfigError("schema", f"no table {name!r} in the schema; known: "
                          f"{', '.join(n or '(top level)' for n in _BY_NAME)}") from None


def keys(name: str) -> tuple[str, ...]:
    """The keys allowed in table ``name`` (what :meth:`Table.check_keys` is given)."""
    return table(name).names()
