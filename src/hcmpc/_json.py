"""The one JSON style of hcmpc: plain types, snake_case keys, never NaN or inf.

Every JSON hcmpc prints or writes (command outputs, ``results.json`` of the
reproductions, benchmark results, certificate reports) goes through
:func:`json_ready` and :func:`dumps`:

- numpy arrays become nested lists, numpy scalars Python numbers, enums
  their values, paths strings, objects with ``to_dict()`` or dataclasses
  their fields;
- a non-finite number becomes ``null``; :func:`finalize` lists the dotted
  path of each such value in ``null_reasons`` with why it is missing;
- :func:`dumps` refuses NaN (``allow_nan=False``), so a missed conversion is
  an error, not invalid JSON.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["dumps", "finalize", "json_float", "json_ready"]


def json_float(value: Any) -> float | None:
    """``float(value)``, or ``None`` for ``None`` and non-finite numbers."""
    if value is None:
        return None
    x = float(value)
    return x if math.isfinite(x) else None


def json_ready(value: Any, path: str = "", reasons: dict[str, str] | None = None) -> Any:
    """Convert ``value`` to JSON types.

    Parameters
    ----------
    value : object
        Anything hcmpc reports.
    path : str
        Dotted path of ``value`` inside the document (for ``reasons``).
    reasons : dict, optional
        Filled with ``path -> why`` for every non-finite number replaced by ``None``.

    Returns
    -------
    object
        Dicts with string keys, lists, ``bool``, ``int``, finite ``float``,
        ``str`` and ``None`` only.
    """
    if reasons is None:
        reasons = {}
    if hasattr(value, "to_dict") and callable(value.to_dict) and not isinstance(value, type):
        value = value.to_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): json_ready(v, f"{path}.{k}" if path else str(k), reasons)
                for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [json_ready(v, f"{path}[{i}]", reasons) for i, v in enumerate(value)]
    if isinstance(value, enum.Enum):
        return json_ready(value.value, path, reasons)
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


def finalize(payload: dict[str, Any], reasons: dict[str, str] | None = None) -> dict[str, Any]:
    """JSON-ready copy of ``payload`` with ``null_reasons`` when a value is null for a reason.

    ``reasons`` gives reasons known beforehand (``{"value_initial": "not
    computed: ..."}``); non-finite numbers found on the way are added.
    """
    reasons = dict(reasons or {})
    out = json_ready(payload, "", reasons)
    if reasons:
        out["null_reasons"] = {**out.get("null_reasons", {}), **reasons}
    return out


def dumps(payload: Any, indent: int | None = 2) -> str:
    """Serialise ``payload`` (converted by :func:`json_ready`) with ``allow_nan=False``."""
    return json.dumps(json_ready(payload), indent=indent, allow_nan=False)
