"""Typed access to the raw TOML tables, with dotted field names in every error.

Every reader takes the dotted name of the field it reads (``"sets.X1.lower"``)
and raises :class:`~hcmpc.exceptions.ConfigError` naming it, what was
expected and what was received. :class:`Table` rejects unknown keys with a
did-you-mean suggestion.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from hcmpc._validate import _scalar, as_float, as_int, as_string, describe, did_you_mean
from hcmpc.exceptions import ConfigError

_MISSING: Any = object()


def join(path: str, key: str | int) -> str:
    """Dotted child name: ``join("sets", "X1") == "sets.X1"``, indices as ``[i]``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def rename_field(field: str, names: Mapping[str, str]) -> str:
    """``field`` with a leading name replaced: ``rename_field("A[0]", {"A": "model.A"})``.

    A name matches the whole field or its start followed by ``[`` or ``.``;
    the longest match wins. Unmatched fields are returned unchanged.
    """
    for name in sorted(names, key=len, reverse=True):
        if field == name or field.startswith((name + "[", name + ".")):
            return names[name] + field[len(name):]
    return field


@contextlib.contextmanager
def fields_as(names: Mapping[str, str]) -> Iterator[None]:
    """Report :class:`ConfigError` raised inside under other field names.

    The library names Python arguments (``Q``, ``X1``, ``N``); the loader
    wraps the constructors it calls so that the same errors name the TOML
    fields (``cost.Q``, ``sets.X1``, ``horizon.N``), and the CLI wraps the
    loader so that they name the flags the user typed (``--N``).
    """
    try:
        yield
    except ConfigError as err:
        new = rename_field(err.field, names)
        if new == err.field:
            raise
        raise err.renamed(new) from err


class Table:
    """A TOML table read at a dotted path.

    Parameters
    ----------
    data : object
        The raw value; anything but a table raises :class:`ConfigError`.
    path : str
        Its dotted name (``""`` for the document root).
    allowed : iterable of str
        The keys this table may hold; others are rejected with a suggestion.
    """

    def __init__(self, data: Any, path: str, allowed: Iterable[str] | None = None) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(path or "config", f"expected a table, got {describe(data)}")
        for key in data:
            if not isinstance(key, str):
                raise ConfigError(path or "config", f"keys must be strings, got {describe(key)}")
        self.data: Mapping[str, Any] = data
        self.path = path
        if allowed is not None:
            self.check_keys(allowed)

    def check_keys(self, allowed: Iterable[str]) -> None:
        allowed = list(allowed)
        for key in self.data:
            if key not in allowed:
                where = f"in [{self.path}]" if self.path else "at the top level"
                raise ConfigError(
                    join(self.path, key),
                    f"unknown key {key!r} {where}{did_you_mean(key, allowed)}; "
                    f"allowed keys: {', '.join(sorted(allowed))}",
                )

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def field(self, key: str) -> str:
        return join(self.path, key)

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise ConfigError(self.field(key), f"missing required key {key!r} in [{self.path}]")
        return default

    def table(self, key: str, allowed: Iterable[str] | None = None,
              required: bool = False) -> Table | None:
        if key not in self.data:
            if required:
                raise ConfigError(self.field(key), f"missing required table [{self.field(key)}]")
            return None
        return Table(self.data[key], self.field(key), allowed)

    def string(self, key: str, default: Any = _MISSING, choices: Iterable[str] | None = None) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        return as_string(self.field(key), value, choices)

    def integer(self, key: str, default: Any = _MISSING, minimum: int | None = None) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        return as_int(self.field(key), value, minimum)

    def number(self, key: str, default: Any = _MISSING, **bounds: Any) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        return as_float(self.field(key), value, **bounds)

    def boolean(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise ConfigError(self.field(key), f"expected true or false, got {describe(value)}")
        return value

    def vector(self, key: str, default: Any = _MISSING, **kw: Any) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        return as_vector(self.field(key), value, **kw)

    def matrix(self, key: str, default: Any = _MISSING, **kw: Any) -> Any:
        if key not in self.data and default is not _MISSING:
            return default
        value = self.raw(key)
        return as_matrix(self.field(key), value, **kw)


def as_vector(field: str, value: Any, *, size: int | None = None, allow_inf: bool = False,
              what: str = "") -> np.ndarray:
    """A flat array of numbers (a bare number is not a vector: write ``[x]``)."""
    if not isinstance(value, list):
        raise ConfigError(field, f"expected an array of numbers, got {describe(value)}")
    out = np.array([_scalar(join(field, i), v, allow_inf) for i, v in enumerate(value)], dtype=float)
    if out.size == 0:
        raise ConfigError(field, "expected a non-empty array of numbers, got []")
    if size is not None and out.size != size:
        raise ConfigError(field, f"expected {size} entries{what}, got {out.size}")
    return out


def as_matrix(field: str, value: Any, *, rows: int | None = None, cols: int | None = None,
              what: str = "", allow_vector: bool = False) -> np.ndarray:
    """A rectangular array of arrays of numbers.

    A bare number is a 1x1 matrix (``R = 0.1``, as in Python), accepted where
    the expected shape allows one row and one column. With ``allow_vector`` a
    flat array is accepted too and returned 1-D (the caller decides what it
    means, e.g. a diagonal).
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool) \
            and rows in (None, 1) and cols in (None, 1):
        return np.array([[_scalar(field, value, False)]], dtype=float)
    if not isinstance(value, list):
        raise ConfigError(
            field, f"expected a matrix (an array of rows, e.g. [[1.0]]), got {describe(value)}"
        )
    if not value:
        raise ConfigError(field, "expected a non-empty matrix, got []")
    if allow_vector and all(not isinstance(v, list) for v in value):
        return as_vector(field, value)
    out_rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list):
            raise ConfigError(
                join(field, i), f"expected a row (an array of numbers), got {describe(row)}"
            )
        out_rows.append([_scalar(f"{field}[{i}][{j}]", v, False) for j, v in enumerate(row)])
    lengths = sorted({len(r) for r in out_rows})
    if len(lengths) != 1 or lengths[0] == 0:
        raise ConfigError(field, f"rows must all have the same non-zero length, got lengths {lengths}")
    mat = np.array(out_rows, dtype=float)
    want_r = rows if rows is not None else mat.shape[0]
    want_c = cols if cols is not None else mat.shape[1]
    if mat.shape != (want_r, want_c):
        r_txt = str(rows) if rows is not None else "m"
        c_txt = str(cols) if cols is not None else "n"
        raise ConfigError(field, f"expected shape ({r_txt}, {c_txt}){what}, got {mat.shape}")
    return mat


def _section(data: dict[str, Any], section: str) -> Any:
    """The table ``section`` of ``data`` (dotted: ``"sets.X1"``), made where missing; a set
    written as a reference (``X2 = "box"``) is the table it names."""
    table: Any = data
    for part in section.split("."):
        if not isinstance(table, dict):
            return None
        inner = table.setdefault(part, {})
        seen = {part}
        while isinstance(inner, str) and inner in table and inner not in seen:  # X2 = "box"
            seen.add(inner)
            inner = table[inner]
        table = inner
    return table


def write_key(data: dict[str, Any], section: str, key: str, value: Any) -> None:
    """``data[section][key] = value`` for a dotted ``section`` (an override of a flag); a set
    that is no table (``X2 = "domain"``) cannot take one."""
    table = _section(data, section)
    if isinstance(table, dict):
        table[key] = value
    elif section.startswith("sets."):
        raise ConfigError(f"{section}.{key}", f"{section} is {table!r}, not a set table: there "
                          "is no constraint to soften")
