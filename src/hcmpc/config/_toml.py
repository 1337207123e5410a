"""Reading a TOML config file with bounds: its size and its nesting depth.

A config is untrusted data; reading one must end in a result or a one-line
:class:`~hcmpc.exceptions.ConfigError`, whatever the file is (``/dev/zero``,
an array nested 2000 deep).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hcmpc.exceptions import ConfigError

#: most bytes of a config file that are read (large matrices fit; /dev/zero does not)
MAX_CONFIG_BYTES = 256 * 2**20
#: deepest nesting of tables and arrays in a config (the schema itself needs about 4)
MAX_NESTING = 64
#: bytes read at a time (``read(MAX_CONFIG_BYTES)`` would allocate the whole bound at once)
CHUNK_BYTES = 2**20


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; every failure is a :class:`ConfigError` naming the file.

    At most :data:`MAX_CONFIG_BYTES` are read (``/dev/zero`` is refused, not
    read until memory runs out), and tables and arrays may nest at most
    :data:`MAX_NESTING` deep.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            raw = _read_bounded(handle, MAX_CONFIG_BYTES + 1)
    except OSError as err:
        raise ConfigError("config", f"cannot read {str(path)!r}: {err.strerror or err}") from err
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError("config", f"{path} is larger than {MAX_CONFIG_BYTES // 2**20} MB; "
                                    "that is no configuration file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError("config", f"{path} is not UTF-8 text ({err.reason} at byte {err.start})") from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("config", f"{path}: malformed TOML: {err}") from err
    except RecursionError as err:
        raise ConfigError("config", f"{path}: tables or arrays nested too deeply (at most "
                                    f"{MAX_NESTING} levels)") from err
    check_nesting(data, str(path))
    return data


def _read_bounded(handle: Any, limit: int) -> bytes:
    """At most ``limit`` bytes of ``handle``, in chunks (memory grows with what is read)."""
    parts: list[bytes] = []
    size = 0
    while size < limit:
        chunk = handle.read(min(CHUNK_BYTES, limit - size))
        if not chunk:
            break
        parts.append(chunk)
        size += len(chunk)
    return b"".join(parts)


def check_nesting(data: Any, where: str = "config") -> None:
    """Refuse data nested deeper than :data:`MAX_NESTING` (checked without recursion)."""
    stack: list[tuple[Any, int]] = [(data, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_NESTING:
            raise ConfigError("config", f"{where}: tables or arrays nested more than "
                                        f"{MAX_NESTING} levels deep")
        if isinstance(item, Mapping):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, (list, tuple)):
            stack.extend((v, depth + 1) for v in item)
