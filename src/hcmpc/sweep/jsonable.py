"""JSON-ready values for sweep rows (one style with the CLI: no NaN or inf, reasons for nulls)."""

from __future__ import annotations

import dataclasses
import enum
import math
from pathlib import Path
from typing import Any

import numpy as np


def _convert(value: Any, path: str, reasons: dict[str, str]) -> Any:
    if hasattr(value, "to_dict") and callable(value.to_dict):
        value = value.to_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _convert(v, f"{path}.{k}" if path else str(k), reasons)
                for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_convert(v, f"{path}[{i}]", reasons) for i, v in enumerate(value)]
    if isinstance(value, enum.Enum):
        return _convert(value.value, path, reasons)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isfinite(x):
            return x
        reasons.setdefault(path, f"not a finite number ({x})")
        return None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


def jsonable(payload: dict[str, Any], reasons: dict[str, str] | None = None) -> dict[str, Any]:
    """JSON types only; a non-finite number becomes ``None`` and its path goes to ``null_reasons``."""
    found = dict(reasons or {})
    out = _convert(payload, "", found)
    if found:
        out["null_reasons"] = {**out.get("null_reasons", {}), **found}
    return out


def one_line(err: BaseException) -> str:
    """An exception's message on one line (its type name when empty)."""
    return " ".join(str(err).split()) or type(err).__name__
