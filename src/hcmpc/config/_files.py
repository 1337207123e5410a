"""Where a configuration comes from: a file, or a built-in config of the package, by name."""

from __future__ import annotations

import logging
from importlib import resources
from pathlib import Path

from hcmpc.config._fields import did_you_mean
from hcmpc.exceptions import ConfigError

#: the logger these functions always wrote to (they lived in the loader)
log = logging.getLogger("hcmpc.config._loader")


def builtin_configs() -> dict[str, Path]:
    """Built-in example configs shipped with the package, by name."""
    folder = resources.files("hcmpc.examples").joinpath("configs")
    out: dict[str, Path] = {}
    if folder.is_dir():
        for item in folder.iterdir():
            if item.name.endswith(".toml"):
                out[item.name[: -len(".toml")]] = Path(str(item))
    return dict(sorted(out.items()))


def _looks_like_path(text: str) -> bool:
    """Whether ``text`` is written as a path (a folder part, ``~`` or a ``.toml`` suffix)."""
    return "/" in text or "\\" in text or text.startswith("~") or text.endswith(".toml")


def resolve_config_path(spec: str | Path) -> Path:
    """A path to an existing file, or the built-in config called ``spec``.

    A bare name (no folder part, no ``.toml`` suffix) that is a built-in
    config always means the built-in, even when a file of that name exists in
    the current folder: write ``./scalar`` for such a file. ``Path`` objects
    and strings written as paths (``examples/scalar.toml``, ``./scalar``,
    ``scalar.toml``) are files; a ``.toml`` name that is no file falls back to
    the built-in of that name. ``"double-integrator"`` and
    ``"double_integrator"`` name the same built-in.
    """
    builtins = builtin_configs()
    key = str(spec).removesuffix(".toml").replace("-", "_")
    bare = isinstance(spec, str) and not _looks_like_path(spec)
    if bare and key in builtins:
        if Path(spec).exists():
            log.warning("config %r is the built-in config %s; the file %r in the current folder is "
                        "not used (write ./%s to use it)", spec, builtins[key], spec, spec)
        return builtins[key]
    path = Path(spec).expanduser()
    if path.is_dir():
        raise ConfigError("config", f"{str(spec)!r} is a directory; give a TOML file or the name "
                                    "of a built-in config")
    if path.exists():
        return path
    if isinstance(spec, str) and "/" not in spec and key in builtins:
        return builtins[key]
    shown = [n.replace("_", "-") for n in builtins]
    raise ConfigError(
        "config",
        f"no file {str(spec)!r} and no built-in config of that name"
        f"{did_you_mean(str(spec).replace('_', '-'), shown)}; built-in configs: {', '.join(shown)}",
    )
