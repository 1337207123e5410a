"""Validators shared by every entry point: one message style for every setting.

Each takes the name of the field it checks (a TOML key, a Python argument)
and raises :class:`~hcmpc.exceptions.ConfigError` naming it, what was
expected and what was received.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import Any

from hcmpc.exceptions import ConfigError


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
