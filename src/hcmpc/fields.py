"""Settings declared once: one field declaration drives validation, TOML, flags and docs.

Every settings class of hcmpc (:mod:`hcmpc.settings`) is a frozen, keyword-only
dataclass deriving from :class:`Settings` whose fields are declared with
:func:`setting`: the default, the type and bounds or choices, a one-line help,
whether the field is a key of the class's TOML table, the flag spelling and the
commands that take the flag. Everything else is computed from that declaration,
in the spirit of scikit-learn's ``_parameter_constraints``:

- validation of the Python keyword (:meth:`Settings.__post_init__`), of the TOML
  key (:meth:`Settings.from_table`) and, through the TOML overrides, of the flag;
- the configuration reference rows (:func:`hcmpc.config.reference.render_markdown`);
- every CLI flag with its help and default (:func:`hcmpc.cli._fieldflags.add_flags`).

A validation error names the Python field (``steps``); the config loader
reports it under the TOML key (``simulation.steps``) and the CLI under the flag
(``--steps``). No default is written outside its field.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

from hcmpc._validate import as_float, as_int, as_string, describe, did_you_mean
from hcmpc.exceptions import ConfigError

#: the kinds of value a field may hold, and how each is written in TOML (for the reference)
KINDS = {"int": "integer", "float": "number", "bool": "boolean", "str": "string",
         "floats": "array of numbers", "path": "string", "table": "table", "object": "string"}
#: the largest integer any setting accepts (C ``int`` of the solvers, no wraparound)
INT_MAX = 2**31 - 1
#: metadata key of a declared field
_SPEC = "hcmpc.field"


@dataclass(frozen=True)
class Spec:
    """How one setting is declared (the metadata of its dataclass field).

    Attributes
    ----------
    help : str
        One sentence (no trailing period): the flag's help, the reference's text.
    kind : str
        One of :data:`KINDS`.
    ge, gt, le, lt : float or None
        Bounds of a number (``ge=1`` for an integer minimum).
    choices : tuple of str or None
        The allowed strings (a ``str`` field), or the strings a ``floats``
        field also accepts (``("auto",)`` for ``sigma``).
    length : int or None
        Entries of a ``floats`` field.
    nullable : bool
        ``None`` is a valid value (a default of ``None`` implies it).
    unset : str
        How help and docs name a ``None`` default (``"none"``, ``"computed"``).
    toml : bool
        The field is a key of its class's TOML table.
    flag : str or None
        The flag spelling; ``None``: ``--`` and the name with dashes; ``""``: no flag.
    negate : bool
        A boolean whose default is true: the flag is ``--no-NAME`` and sets false.
    commands : tuple of str
        The ``hcmpc`` commands that take the flag.
    metavar : str or None
        Placeholder of the value in usage lines.
    dest : str or None
        Attribute of the parsed namespace when the name is not unique among the
        flags of a command (``disturbance_seed`` beside ``[certify] seed``);
        ``None``: the name.
    check : callable or None
        ``check(name, value) -> value`` after the kind's own check (cross-field
        rules stay in the class's ``validate``).
    parse : callable or None
        ``parse(name, value) -> value`` instead of the kind's own check (the
        bounds are still declared, for the docs and the generated tests).
    """

    help: str
    kind: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    nullable: bool = False
    unset: str = "none"
    toml: bool = True
    flag: str | None = None
    negate: bool = False
    commands: tuple[str, ...] = ()
    metavar: str | None = None
    dest: str | None = None
    check: Callable[[str, Any], Any] | None = None
    parse: Callable[[str, Any], Any] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown field kind {self.kind!r}; known: {', '.join(KINDS)}")
        if self.negate and self.kind != "bool":
            raise ValueError("only a boolean field can have a --no- flag")


def setting(default: Any = None, help: str = "", *, kind: str | None = None,
            default_factory: Callable[[], Any] | None = None, **spec: Any) -> Any:
    """A dataclass field declared with its :class:`Spec` (the kind inferred from the default)."""
    if kind is None:
        kind = _infer_kind(default if default_factory is None else default_factory())
    declared = Spec(help=help, kind=kind, nullable=spec.pop("nullable", default is None
                                                            and default_factory is None), **spec)
    metadata = {_SPEC: declared}
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _infer_kind(default: Any) -> str:
    for kind, types in (("bool", bool), ("int", int), ("float", float), ("str", str),
                        ("table", dict)):
        if isinstance(default, types):
            return kind
    raise ValueError(f"give kind= for a field whose default is {default!r}")


@dataclass(frozen=True)
class Declared:
    """One field of a settings class: its name, default and :class:`Spec`."""

    owner: type[Settings]
    name: str
    default: Any
    spec: Spec

    @property
    def table(self) -> str:
        """The TOML table of the class (``"simulation"``)."""
        return self.owner.TABLE

    @property
    def key(self) -> str:
        """Dotted TOML field (``"simulation.steps"``)."""
        return f"{self.table}.{self.name}"

    @property
    def flag(self) -> str | None:
        """The flag (``--time-limit``, ``--no-baseline``), or ``None``."""
        if self.spec.flag == "" or not self.spec.commands:
            return None
        if self.spec.flag is not None:
            return self.spec.flag
        return ("--no-" if self.spec.negate else "--") + self.name.replace("_", "-")

    @property
    def dest(self) -> str:
        """Attribute of the parsed namespace: the declared ``dest``, else an explicit flag's own
        spelling (two tables' fields of one name, ``--soft-X1`` and ``--soft-X2``, need two)."""
        if self.spec.dest:
            return ("no_" if self.spec.negate else "") + self.spec.dest
        if self.spec.flag:
            return self.spec.flag.lstrip("-").replace("-", "_")
        return ("no_" if self.spec.negate else "") + self.name

    def shown_default(self) -> str:
        """The default as help and docs show it (``200``, ``1e-06``, ``true``, ``none``)."""
        return show(self.default, self.spec.unset)

    def validate(self, value: Any, name: str | None = None) -> Any:
        """``value`` checked against the declaration; errors name ``name`` (default: the field)."""
        return check_value(self.spec, name or self.name, value)


def show(value: Any, unset: str = "none", *, toml: bool = False) -> str:
    """A value as help shows it, or with ``toml`` as a TOML literal (strings quoted, floats
    in full: ``600.0``, not ``600``)."""
    if value is None:
        return unset
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if toml else f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"' if toml else value
    if isinstance(value, dict):
        return "{}" if not value else repr(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(show(v, toml=toml) for v in value) + "]"
    return str(value)


def _bounds(spec: Spec) -> dict[str, float]:
    return {k: v for k in ("ge", "gt", "le", "lt") if (v := getattr(spec, k)) is not None}


def check_value(spec: Spec, name: str, value: Any) -> Any:
    """The value of a field declared by ``spec``, converted, or a :class:`ConfigError`."""
    if value is None:
        if spec.nullable:
            return None
        raise ConfigError(name, f"a value is required ({spec.help})")
    out = (spec.parse or partial(_CHECKS[spec.kind], spec))(name, value)
    return spec.check(name, out) if spec.check is not None else out


def _int(spec: Spec, name: str, value: Any) -> int:
    low = spec.ge if spec.ge is not None else (spec.gt + 1 if spec.gt is not None else None)
    out = as_int(name, value, None if low is None else int(low))
    high = min(INT_MAX, int(spec.le) if spec.le is not None else INT_MAX)
    if out > high:
        raise ConfigError(name, f"expected an integer <= {high}, got {out}")
    return out


def _float(spec: Spec, name: str, value: Any) -> float:
    return as_float(name, value, **_bounds(spec))


def _bool(spec: Spec, name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(name, f"expected true or false, got {describe(value)}")
    return value


def _str(spec: Spec, name: str, value: Any) -> str:
    out = as_string(name, value, spec.choices)
    if not out.strip():
        raise ConfigError(name, "expected a non-empty string")
    return out


def _floats(spec: Spec, name: str, value: Any) -> tuple[float, ...] | str:
    if spec.choices and isinstance(value, str) and value in spec.choices:
        return value
    what = f"{spec.length} numbers" if spec.length else "numbers"
    alt = f" or one of {', '.join(map(repr, spec.choices))}" if spec.choices else ""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ConfigError(name, f"expected {what}{alt}, got {describe(value)}")
    items = tuple(value)
    if spec.length is not None and len(items) != spec.length:
        raise ConfigError(name, f"expected {what}{alt}, got {len(items)} entries")
    return tuple(as_float(f"{name}[{i}]", v, **_bounds(spec)) for i, v in enumerate(items))


def _path(spec: Spec, name: str, value: Any) -> Path:
    if not isinstance(value, (str, Path)) or not str(value).strip():
        raise ConfigError(name, f"expected a file name, got {describe(value)}")
    return Path(value)


def _table(spec: Spec, name: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(name, f"expected a table, got {describe(value)}")
    return dict(value)


def _object(spec: Spec, name: str, value: Any) -> Any:
    return value


_CHECKS: dict[str, Callable[[Spec, str, Any], Any]] = {
    "int": _int, "float": _float, "bool": _bool, "str": _str, "floats": _floats,
    "path": _path, "table": _table, "object": _object,
}


class Settings:
    """Base of the settings dataclasses (frozen, keyword-only, fields from :func:`setting`).

    A subclass names its TOML table in ``TABLE`` and may add cross-field rules
    in :meth:`validate`. Constructing it validates every field; :meth:`replace`
    and :meth:`from_table` validate the same way.
    """

    TABLE: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for field in self.declared():
            object.__setattr__(self, field.name, field.validate(getattr(self, field.name)))
        self.validate()

    def validate(self) -> None:
        """Rules across fields (after every field's own check); raise :class:`ConfigError`."""

    @classmethod
    def declared(cls) -> tuple[Declared, ...]:
        """Every declared field, in declaration order."""
        out = []
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            spec = f.metadata.get(_SPEC)
            if spec is None:
                continue
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
            out.append(Declared(cls, f.name, default, spec))
        return tuple(out)

    @classmethod
    def field(cls, name: str) -> Declared:
        """The declaration of ``name``."""
        for field in cls.declared():
            if field.name == name:
                return field
        raise KeyError(name)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in cls.declared())

    @classmethod
    def toml_keys(cls) -> tuple[str, ...]:
        """The keys of the class's TOML table."""
        return tuple(f.name for f in cls.declared() if f.spec.toml)

    @classmethod
    def check_names(cls, names: Iterable[str], what: str = "option") -> None:
        """Refuse names that are no field, with a did-you-mean suggestion."""
        known = cls.names()
        for name in names:
            if name not in known:
                raise ConfigError(name, f"unknown {cls.TABLE or cls.__name__} {what}"
                                        f"{did_you_mean(name, known)}; known: {', '.join(known)}")

    def replace(self, **changes: Any) -> Self:
        """A validated copy with ``changes``; unknown names are a :class:`ConfigError`."""
        self.check_names(changes)
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @classmethod
    def from_table(cls, data: Mapping[str, Any] | None, path: str | None = None,
                   extra: Mapping[str, Any] | None = None) -> Self:
        """The settings of a TOML table; errors name ``path.key`` (default: the class's table).

        ``extra`` are values that do not come from the file (a default taken from
        the model, for instance); the table's own keys win over them.
        """
        path = cls.TABLE if path is None else path
        data = {} if data is None else data
        allowed = cls.toml_keys()
        for key in data:
            if key not in allowed:
                where = f"in [{path}]" if path else "at the top level"
                raise ConfigError(f"{path}.{key}" if path else key,
                                  f"unknown key {key!r} {where}{did_you_mean(key, allowed)}; "
                                  f"allowed keys: {', '.join(sorted(allowed))}")
        values = {**(extra or {}), **{k: (tuple(v) if isinstance(v, list) and
                                  cls.field(k).spec.kind == "floats" else v)
                              for k, v in data.items()}}
        try:
            return cls(**values)
        except ConfigError as err:
            raise err.renamed(f"{path}.{err.field}" if path else err.field) from None

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON-ready values (tuples as lists, paths as strings)."""
        out: dict[str, Any] = {}
        for field in self.declared():
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, Path):
                value = str(value)
            elif isinstance(value, float) and not math.isfinite(value):
                value = str(value)
            out[field.name] = value
        return out
