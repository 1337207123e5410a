"""Import exactly the module files that were checked (code directories of a configuration).

:mod:`hcmpc.config._imports` registers each code directory as a private
package ``_hcmpc_code_<hash>``. Every module under such a name — the module a
reference names, its parent packages, and whatever it imports relatively
(``from . import helpers``) or by its private absolute name — is found by
:class:`CheckedFinder`, installed first on :data:`sys.meta_path`, never by
Python's path finders. The finder resolves a name the way Python would (a
package ``name/`` before a module ``name.py``), then checks what it found:

* the file (and every package folder on the way) resolves inside the code
  directory — a symbolic link out of it is refused, also for a folder
  ``shadow/`` that would win over a real ``shadow.py``;
* it is a regular file owned by the current user (or root) and not writable
  by other users (:func:`hcmpc.cache.file_problem`);

and loads exactly those bytes: the source is read once from the checked file
and compiled here, so no bytecode is read from (or written to) the folder's
``__pycache__``, and extension modules (``name.cpython-*.so``) are never
loaded from a code directory. A name it cannot resolve is a
:class:`ModuleNotFoundError` from the finder itself, so Python's own finders
never look in a code directory either.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import stat
import sys
import threading
import types
from pathlib import Path

from hcmpc.cache import file_problem

#: alias root package name -> its code directory (resolved)
_ROOTS: dict[str, Path] = {}
_LOCK = threading.Lock()


class UntrustedCodeError(ImportError):
    """A module file of a code directory failed the checks; nothing of it was run."""


def register_root(name: str, directory: Path) -> None:
    """Serve the modules of the private package ``name`` from ``directory`` (checked)."""
    with _LOCK:
        _ROOTS[name] = directory
        if not any(isinstance(f, CheckedFinder) for f in sys.meta_path):
            sys.meta_path.insert(0, CheckedFinder())


def module_exists(directory: Path, module_name: str) -> bool:
    """Whether ``module_name`` names a package or module file in ``directory`` (unchecked)."""
    base = directory.joinpath(*module_name.split("."))
    return base.is_dir() or base.with_suffix(".py").is_file()


def _inside(root: Path, path: Path) -> Path:
    """``path`` resolved, refused when it leads out of ``root``."""
    try:
        real = path.resolve(strict=True)
    except (OSError, RuntimeError) as err:
        raise UntrustedCodeError(f"{path} cannot be resolved ({err})") from err
    if not real.is_relative_to(root):
        raise UntrustedCodeError(
            f"module file {path} is a link to {real}, outside {root}; copy the file there or "
            f"pass --code-dir {real.parent}")
    return real


def _private(path: Path, real: Path, folder: bool = False) -> None:
    """Refuse a file or folder another user owns or may write."""
    if folder:
        info = real.stat()
        other = hasattr(os, "getuid") and info.st_uid not in (os.getuid(), 0)
        why = (f"is owned by another user (uid {info.st_uid})" if other else
               f"is writable by other users (mode {stat.S_IMODE(info.st_mode):o})"
               if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH) else None)
    else:
        why = file_problem(real)
        if why and why.startswith("is owned by another user") and real.stat().st_uid == 0:
            why = None  # root's files are as trustworthy as the interpreter itself
    if why:
        raise UntrustedCodeError(f"module file {path} {why}; a code directory's files must be "
                                 "yours and writable by you only")


def _read_checked(path: Path, real: Path) -> bytes:
    """The bytes of ``real``, read through one descriptor whose file is the checked one."""
    before = real.stat()
    fd = os.open(real, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(handle.fileno())
        if (info.st_ino, info.st_dev) != (before.st_ino, before.st_dev):
            raise UntrustedCodeError(f"module file {path} changed while it was checked")
        return handle.read()


class CheckedLoader(importlib.abc.Loader):
    """Executes source bytes read from a checked file (compiled here, no bytecode cache)."""

    def __init__(self, path: str, source: bytes) -> None:
        self.path = path
        self.source = source

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> None:
        return None  # the default module object

    def exec_module(self, module: types.ModuleType) -> None:
        code = compile(self.source, self.path, "exec", dont_inherit=True)
        exec(code, module.__dict__)  # noqa: S102 - the user's checked module file


class CheckedFinder(importlib.abc.MetaPathFinder):
    """Finds the modules of code directories, and only after checking them (module docstring)."""

    def find_spec(self, fullname: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        root_name = fullname.split(".", 1)[0]
        root = _ROOTS.get(root_name)
        if root is None or fullname == root_name:
            return None
        parts = fullname.split(".")[1:]
        folder = root.joinpath(*parts[:-1])
        for k in range(1, len(parts)):  # the parent packages were imported (and checked) first
            _inside(root, root.joinpath(*parts[:k]))
        base = folder / parts[-1]
        if base.is_dir():
            real_dir = _inside(root, base)
            _private(base, real_dir, folder=True)
            init = base / "__init__.py"
            if init.exists() or init.is_symlink():
                return self._spec(fullname, root, init, package=real_dir)
            spec = importlib.machinery.ModuleSpec(fullname, CheckedLoader(str(base), b""),
                                                  is_package=True)
            spec.submodule_search_locations = [str(real_dir)]  # a folder without __init__.py
            return spec
        module = base.with_suffix(".py")
        if module.exists() or module.is_symlink():
            return self._spec(fullname, root, module)
        raise ModuleNotFoundError(f"no module file {'/'.join(parts)}.py (or package "
                                  f"{'/'.join(parts)}/__init__.py) in {root}", name=fullname)

    @staticmethod
    def _spec(fullname: str, root: Path, path: Path,
              package: Path | None = None) -> importlib.machinery.ModuleSpec:
        real = _inside(root, path)
        _private(path, real)
        loader = CheckedLoader(str(real), _read_checked(path, real))
        return importlib.util.spec_from_file_location(
            fullname, real, loader=loader,
            submodule_search_locations=None if package is None else [str(package)])
