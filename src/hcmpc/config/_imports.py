"""Resolve ``"package.module:function"`` references to user code."""

from __future__ import annotations

import importlib
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError

_REFERENCE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*$")


def is_reference(text: object) -> bool:
    """Whether ``text`` looks like ``"package.module:function"``."""
    return isinstance(text, str) and ":" in text


def import_callable(field: str, spec: Any, base_dir: Path | None = None) -> Callable:
    """Import ``"package.module:function"`` and return the callable.

    The directory of the configuration file (``base_dir``) is searched first,
    so that a model module can sit next to its TOML file.
    """
    if not isinstance(spec, str) or not _REFERENCE.match(spec):
        raise ConfigError(
            field,
            f"expected a reference 'package.module:function', got {spec!r}",
        )
    module_name, attr = spec.split(":")
    added = False
    if base_dir is not None and str(base_dir) not in sys.path:
        sys.path.insert(0, str(base_dir))
        added = True
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # user code: report whatever it raised
        raise ConfigError(
            field, f"could not import module {module_name!r} of {spec!r}: "
            f"{type(err).__name__}: {err}"
        ) from err
    finally:
        if added:
            sys.path.remove(str(base_dir))
    fun = getattr(module, attr, None)
    if fun is None:
        raise ConfigError(field, f"module {module_name!r} has no attribute {attr!r}")
    if not callable(fun):
        raise ConfigError(field, f"{spec!r} is a {type(fun).__name__}, not a function")
    return fun
