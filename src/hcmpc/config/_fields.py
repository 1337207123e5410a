"""Typed access to the raw TOML tables, with dotted field names in every error.

Every reader takes the dotted name of the field it reads (``"sets.X1.lower"``)
and raises :class:`~hcmpc.exceptions.ConfigError` naming it, what was
expected and what was received. :class:`Table` rejects unknown keys with a
did-you-mean suggestion.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError

_MISSING: Any = object()


def describe(value: Any) -> str:
    """Short description of a received value for error messages."""
    kind = type(value).__name__
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    names = {"str": "string", "int": "integer", "float": "number", "bool": "boolean",
             "list": "array", "dict": "table"}
    return f"{names.get(kind, kind)} {text}"


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` when a close match exists, else ``""``."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in choices}
        if word.lower() in lowered:
            close = [lowered[word.lower()]]
    return f" (did you mean {close[0]!r}?)" if close else ""


def join(path: str, key: str | int) -> str:
    """Dotted child name: ``join("sets", "X1") == "sets.X1"``, indices as ``[i]``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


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


def as_string(field: str, value: Any, choices: Iterable[str] | None = None) -> str:
    if not isinstance(value, str):
        raise ConfigError(field, f"expected a string, got {describe(value)}")
    if choices is not None:
        choices = list(choices)
        if value not in choices:
            raise ConfigError(
                field,
                f"expected one of {', '.join(repr(c) for c in choices)}, got {value!r}"
                f"{did_you_mean(value, choices)}",
            )
    return value


def as_int(field: str, value: Any, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(field, f"expected an integer, got {describe(value)}")
    if minimum is not None and value < minimum:
        raise ConfigError(field, f"expected an integer >= {minimum}, got {value}")
    return int(value)


def _scalar(field: str, value: Any, allow_inf: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(field, f"expected a number, got {describe(value)}")
    try:
        x = float(value)
    except OverflowError as err:
        raise ConfigError(field, f"number {value} is too large for a float") from err
    if math.isnan(x):
        raise ConfigError(field, "expected a number, got nan")
    if math.isinf(x) and not allow_inf:
        raise ConfigError(field, f"expected a finite number, got {x}")
    return x


def as_float(field: str, value: Any, *, allow_inf: bool = False, gt: float | None = None,
             ge: float | None = None, lt: float | None = None, le: float | None = None) -> float:
    """A number, optionally restricted to an interval."""
    x = _scalar(field, value, allow_inf)
    lo = f"> {gt}" if gt is not None else f">= {ge}" if ge is not None else None
    hi = f"< {lt}" if lt is not None else f"<= {le}" if le is not None else None
    bad = ((gt is not None and not x > gt) or (ge is not None and not x >= ge)
           or (lt is not None and not x < lt) or (le is not None and not x <= le))
    if bad:
        if lo and hi:
            want = f"a number in {'(' if gt is not None else '['}{gt if gt is not None else ge}, " \
                   f"{lt if lt is not None else le}{')' if lt is not None else ']'}"
        else:
            want = f"a number {lo or hi}"
        raise ConfigError(field, f"expected {want}, got {x}")
    return x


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

    With ``allow_vector`` a flat array is accepted too and returned 1-D (the
    caller decides what it means, e.g. a diagonal).
    """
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
