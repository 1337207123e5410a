"""Resolve ``"module:function"`` references of a configuration to user code.

The trust model: a configuration file is data. The only code it may name is

* a module *file* in a code directory: the folder of the configuration file
  and the folders the user names (``--code-dir DIR``, ``code_dirs=``). The
  file is loaded from that folder only (``model.py`` or ``model/__init__.py``,
  submodules ``pkg/sub.py``), never looked up on ``sys.path``, so a config
  cannot reach the standard library or an installed package this way. What is
  imported is exactly the file that was checked (:mod:`hcmpc.config._codefiles`):
  it and every package on its import path, and every module it imports
  relatively, must resolve inside the folder (a symbolic link out of it is
  refused) and be the user's own, not writable by others; the source is
  compiled from the checked file, never from a ``__pycache__``, and extension
  modules are never loaded from a code directory;
* a module the user allows by name (``--allow-module NAME``,
  ``allow_modules=``), imported normally; allowing ``pkg`` allows ``pkg.sub``.

Anything else (``"os:system"``, ``"subprocess:run"``, ``"hcmpc.reproduce:run"``)
is a :class:`~hcmpc.exceptions.ConfigError` raised before any import.
Modules from a code directory are registered under a private name
(``_hcmpc_code_<hash>.model``), so two configs with a ``model.py`` each do not
see each other's module, and helper modules beside them are imported
relatively (``from . import helpers``).

The policy in force is set by :func:`code_policy` for the duration of one
:func:`~hcmpc.config.parse_config` call (joined with an enclosing one, such
as the CLI's); without one, only the folder passed as ``base_dir`` is searched.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import importlib
import importlib.machinery
import re
import sys
import types
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc.config._codefiles import UntrustedCodeError, module_exists, register_root
from hcmpc.exceptions import ConfigError, HCMPCError

_REFERENCE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*$")
_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
#: prefix of the private package each code directory is loaded under
ALIAS_PREFIX = "_hcmpc_code_"


@dataclass(frozen=True)
class CodePolicy:
    """Where ``"module:function"`` references may resolve.

    Attributes
    ----------
    code_dirs : tuple of Path
        Folders whose module files may be loaded (searched in order, after
        the configuration file's own folder).
    allow_modules : tuple of str
        Importable modules (and their submodules) the user allows by name.
    """

    code_dirs: tuple[Path, ...] = ()
    allow_modules: tuple[str, ...] = ()

    @classmethod
    def make(cls, code_dirs: Sequence[str | Path] = (),
             allow_modules: Sequence[str] = ()) -> CodePolicy:
        """A checked policy: existing folders, valid module names.

        Raises
        ------
        ConfigError
            ``code_dirs`` names something that is not a folder, or
            ``allow_modules`` a string that is not a module name.
        """
        if isinstance(code_dirs, (str, Path)) or isinstance(allow_modules, str):
            raise ConfigError("code_dirs", "code_dirs and allow_modules take a list, not a string")
        dirs = []
        for d in code_dirs:
            path = Path(d).expanduser()
            if not path.is_dir():
                raise ConfigError("--code-dir", f"{str(d)!r} is not a directory")
            dirs.append(path.resolve())
        names = []
        for name in allow_modules:
            if not isinstance(name, str) or not _MODULE.match(name):
                raise ConfigError("--allow-module", f"expected a module name such as 'mypkg' or "
                                                    f"'mypkg.models', got {name!r}")
            names.append(name)
        return cls(tuple(dirs), tuple(names))

    def merged(self, other: CodePolicy | None) -> CodePolicy:
        """Both policies' folders and modules (``self``'s first)."""
        if other is None:
            return self
        dirs = self.code_dirs + tuple(d for d in other.code_dirs if d not in self.code_dirs)
        mods = self.allow_modules + tuple(m for m in other.allow_modules
                                          if m not in self.allow_modules)
        return CodePolicy(dirs, mods)

    def allows(self, module: str) -> bool:
        """Whether ``module`` is allowed by name (itself or a parent package)."""
        return any(module == a or module.startswith(a + ".") for a in self.allow_modules)


_POLICY: contextvars.ContextVar[CodePolicy | None] = contextvars.ContextVar(
    "hcmpc_code_policy", default=None)


def current_policy() -> CodePolicy:
    """The policy in force (the empty one, outside :func:`code_policy`)."""
    return _POLICY.get() or CodePolicy()


@contextlib.contextmanager
def code_policy(policy: CodePolicy) -> Iterator[CodePolicy]:
    """Make ``policy`` (joined with any enclosing one) what :func:`import_callable` applies.

    The CLI wraps each command in one built from ``--code-dir`` and
    ``--allow-module``, so every config a command loads sees them.
    """
    policy = policy.merged(_POLICY.get())
    token = _POLICY.set(policy)
    try:
        yield policy
    finally:
        _POLICY.reset(token)


def is_reference(text: object) -> bool:
    """Whether ``text`` looks like ``"package.module:function"``."""
    return isinstance(text, str) and ":" in text


def _hint(policy: CodePolicy, dirs: Sequence[Path]) -> str:
    where = ", ".join(str(d) for d in dirs) if dirs else "no code directory (the config is not a file)"
    allowed = f"; allowed modules: {', '.join(policy.allow_modules)}" if policy.allow_modules else ""
    return (f"searched {where}{allowed}. A config may only run a module file beside it or in a "
            "folder given with --code-dir DIR, or a module allowed with --allow-module NAME "
            "(Python: code_dirs=, allow_modules=); see docs/trust-and-faults.md")


def _alias_root(directory: Path) -> str:
    """The private package a code directory is loaded under (created on first use)."""
    digest = hashlib.sha256(str(directory).encode()).hexdigest()[:16]
    name = f"{ALIAS_PREFIX}{digest}"
    if name not in sys.modules:
        root = types.ModuleType(name, f"hcmpc code directory {directory}")
        spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
        spec.submodule_search_locations = [str(directory)]
        root.__spec__ = spec
        root.__path__ = [str(directory)]
        root.__package__ = name
        register_root(name, directory)
        sys.modules[name] = root
    return name


def _guard(field: str, prefix: str, call: Callable[[], Any]) -> Any:
    """Run user code; BaseExceptions other than interrupts become a ConfigError after ``prefix``."""
    try:
        return call()
    except (HCMPCError, KeyboardInterrupt):
        raise
    except UntrustedCodeError as err:  # a module file failed the checks: none of it ran
        raise ConfigError(field, f"{prefix}: refused: {err}") from None
    except Exception as err:  # user code: report whatever it raised
        raise ConfigError(field, f"{prefix}: {type(err).__name__}: {err}") from err
    except BaseException as err:  # SystemExit, GeneratorExit: user code must not end the run
        raise ConfigError(field, f"{prefix}: it raised {_exit_text(err)}") from err


def _exit_text(err: BaseException) -> str:
    detail = f"({err})" if str(err) else ""
    return (f"{type(err).__name__}{detail}; user code must return or raise an exception, "
            "not exit")


def _load(field: str, spec: str, module_name: str, dirs: Sequence[Path],
          policy: CodePolicy) -> types.ModuleType:
    if policy.allows(module_name):
        return _guard(field, f"could not import module {module_name!r} of {spec!r}",
                      functools.partial(importlib.import_module, module_name))
    for directory in dirs:
        if not module_exists(directory, module_name):
            continue
        alias = f"{_alias_root(directory.resolve())}.{module_name}"
        return _guard(field, f"could not import module {module_name!r} of {spec!r}",
                      functools.partial(importlib.import_module, alias))
    raise ConfigError(field, f"could not import module {module_name!r} of {spec!r}: no file "
                             f"{module_name.replace('.', '/')}.py in a code directory; "
                             f"{_hint(policy, dirs)}")


def import_callable(field: str, spec: Any, base_dir: Path | None = None) -> Callable:
    """Resolve ``"module:function"`` under the current :class:`CodePolicy`.

    Parameters
    ----------
    field : str
        The dotted config field, for messages (``"model.f"``).
    spec : str
        The reference.
    base_dir : Path, optional
        The configuration file's folder (searched first).

    Returns
    -------
    callable
        The function, wrapped so that a ``SystemExit`` (or another
        non-``Exception`` error) it raises becomes a :class:`ConfigError`
        naming the reference; ordinary exceptions pass through unchanged.

    Raises
    ------
    ConfigError
        A malformed reference, a module outside the policy, an import that
        fails, or a missing or non-callable attribute.
    """
    if not isinstance(spec, str) or not _REFERENCE.match(spec):
        raise ConfigError(
            field,
            f"expected a reference 'package.module:function', got {spec!r}",
        )
    policy = current_policy()
    module_name, attr = spec.split(":")
    dirs: list[Path] = []
    for d in ([base_dir] if base_dir is not None else []) + list(policy.code_dirs):
        path = Path(d).resolve()
        if path not in dirs:
            dirs.append(path)
    module = _load(field, spec, module_name, dirs, policy)
    fun = getattr(module, attr, None)
    if fun is None:
        raise ConfigError(field, f"module {module_name!r} has no attribute {attr!r}")
    if not callable(fun):
        raise ConfigError(field, f"{spec!r} is a {type(fun).__name__}, not a function")
    return _exit_guarded(field, spec, fun)


def _exit_guarded(field: str, spec: str, fun: Callable) -> Callable:
    @functools.wraps(fun)
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            return fun(*args, **kwargs)
        except (Exception, KeyboardInterrupt):
            raise
        except BaseException as err:  # SystemExit: user code must not end the run
            raise ConfigError(field, f"calling {spec} raised {_exit_text(err)}") from err

    return call
