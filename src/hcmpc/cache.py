"""hcmpc's private on-disk cache (``$HCMPC_CACHE_DIR`` or ``~/.cache/hcmpc``).

The cache is private by construction: its directory is created ``0700`` and
its files ``0600`` whatever the umask, and a directory that is not owned by
the current user or is writable by others is refused (:class:`CacheUnavailable`
with a one-line reason). Entries are written atomically (temporary file and
rename) and carry a SHA-256 of their content that is verified before use, so
a truncated, corrupted or planted entry is treated as missing and recomputed.

Callers treat :class:`CacheUnavailable` as "no cache": they compute without
it (and say so once), they never fail because of it.

Layout: ``<root>/<kind>/<key>.json`` for JSON entries (:func:`load_json`,
:func:`store_json`) and ``<root>/<kind>/<name>_<key>.so`` with a content
record ``<name>_<key>.json`` for compiled libraries (:func:`check_library`,
:func:`install_library`): the solver kernels
(:func:`hcmpc.compilation.compile_library`, ``kernels``) and the ``export-c``
backend's libraries (:func:`hcmpc.compilation.verified_library`, ``export``). Temporary files and build
folders start with a dot; those left by a killed process are removed by
:func:`remove_stale`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import stat
import time
from pathlib import Path
from typing import Any

from hcmpc._io import atomic_write_text
from hcmpc.exceptions import HCMPCError

#: permission bits of the cache directory and of its files
DIR_MODE = 0o700
FILE_MODE = 0o600
#: version of the content record of a compiled library (:func:`check_library`)
RECORD_VERSION = 1
log = logging.getLogger(__name__)


class CacheUnavailable(HCMPCError):
    """The cache directory cannot be used safely (the message says why)."""


def cache_root() -> Path:
    """The configured cache directory (not created, not checked)."""
    env = os.environ.get("HCMPC_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "hcmpc"


def _check_private(path: Path) -> None:
    info = path.lstat()
    if stat.S_ISLNK(info.st_mode):
        raise CacheUnavailable(f"cache directory {path} is a symbolic link; refusing to use it")
    if not stat.S_ISDIR(info.st_mode):
        raise CacheUnavailable(f"cache path {path} exists and is not a directory")
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise CacheUnavailable(f"cache directory {path} is owned by another user (uid "
                               f"{info.st_uid}); set HCMPC_CACHE_DIR to a directory of yours")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CacheUnavailable(f"cache directory {path} is writable by other users (mode "
                               f"{stat.S_IMODE(info.st_mode):o}); run chmod 700 on it")


def cache_dir(*parts: str) -> Path:
    """A private subdirectory of the cache, created ``0700`` if missing.

    Raises
    ------
    CacheUnavailable
        The directory cannot be created or is not private.
    """
    root = cache_root()
    path = root.joinpath(*parts)
    try:
        for folder in [root, *(root.joinpath(*parts[: i + 1]) for i in range(len(parts)))]:
            if not folder.exists():
                folder.mkdir(mode=DIR_MODE)
                os.chmod(folder, DIR_MODE)  # mkdir's mode is filtered by the umask
            _check_private(folder)
    except CacheUnavailable:
        raise
    except OSError as err:
        raise CacheUnavailable(f"cache directory {path} cannot be used: "
                               f"{err.strerror or err}") from err
    return path


def content_key(*parts: Any) -> str:
    """A stable hex key for JSON-serialisable ``parts`` (SHA-256, 32 hex digits)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:32]


def _digest(payload: Any) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def load_json(kind: str, key: str) -> Any | None:
    """The payload stored under ``(kind, key)``, or None if missing or failing verification.

    Raises
    ------
    CacheUnavailable
        The cache directory is not usable.
    """
    path = cache_dir(kind) / f"{key}.json"
    try:
        path.lstat()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise CacheUnavailable(f"cache entry {path} cannot be read: {err.strerror or err}") from err
    problem = file_problem(path)  # refused like a kernel library: a link, another owner, mode
    if problem is not None:
        log.warning("cache entry %s %s; not used (computed again)", path, problem)
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(record, dict) or record.get("key") != key or "payload" not in record:
        return None
    try:
        if record.get("sha256") != _digest(record["payload"]):
            return None
    except (TypeError, ValueError):
        return None
    return record["payload"]


def store_json(kind: str, key: str, payload: Any) -> Path:
    """Store ``payload`` (JSON-serialisable, finite numbers only) atomically under ``(kind, key)``.

    Raises
    ------
    CacheUnavailable
        The cache directory is not usable or the entry cannot be written.
    """
    path = cache_dir(kind) / f"{key}.json"
    record = {"key": key, "sha256": _digest(payload), "payload": payload}
    try:
        atomic_write_text(path, json.dumps(record, allow_nan=False), mode=FILE_MODE)
    except OSError as err:
        raise CacheUnavailable(f"cache entry {path} cannot be written: "
                               f"{err.strerror or err}") from err
    return path


def file_problem(path: Path, *, secret: bool = False) -> str | None:
    """Why the file at ``path`` must not be trusted, or None when it is private and ours.

    Returns ``"missing"`` for a file that does not exist; otherwise a phrase
    such as ``"is writable by other users (mode 666)"``. A ``secret`` (a key) must not
    be readable by other users either.
    """
    try:
        info = path.lstat()
    except FileNotFoundError:
        return "missing"
    except OSError as err:
        return f"cannot be read ({err.strerror or err})"
    if not stat.S_ISREG(info.st_mode):
        return "is not a regular file"
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        return f"is owned by another user (uid {info.st_uid})"
    if secret and info.st_mode & 0o077:
        return f"can be read or written by other users (mode {stat.S_IMODE(info.st_mode):o})"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by other users (mode {stat.S_IMODE(info.st_mode):o})"
    return None


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def remove_stale(directory: Path, max_age_s: float = 86400.0) -> list[Path]:
    """Remove temporary files and build folders that a killed process left in ``directory``.

    Entries starting with ``.`` and ending in ``.tmp`` (atomic writes) or
    named ``.build-<pid>-*`` (compiler runs) are removed when their process
    is gone or they are older than ``max_age_s``; those of live processes
    are kept. Returns what was removed; failures are ignored.
    """
    removed: list[Path] = []
    try:
        entries = list(directory.iterdir())
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        name = entry.name
        if not name.startswith("."):
            continue
        pid: int | None = None
        if name.startswith(".build-"):
            with contextlib.suppress(ValueError, IndexError):
                pid = int(name.split("-")[1])
        elif not name.endswith(".tmp"):
            continue
        try:
            age = now - entry.lstat().st_mtime
        except OSError:
            continue
        gone = pid is not None and pid != os.getpid() and not _pid_alive(pid)
        if not gone and age < max_age_s:
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
        except OSError:
            continue
    return removed


# -- compiled libraries: ``<name>_<key>.so`` beside its content record ``<name>_<key>.json``

def record_path(target: Path) -> Path:
    """The content record beside the library ``target``."""
    return target.with_suffix(".json")


def check_library(target: Path, key: str) -> tuple[str | None, str]:
    """``(problem, sha256)``: why ``target`` must be rebuilt (None: it is good) and its hash.

    Good means: a regular file (not a link) owned by this user, not writable by
    others, with a trustworthy record of this ``key`` whose size and SHA-256 it has.
    """
    problem = file_problem(target)
    if problem is not None:
        return problem, ""
    record_file = record_path(target)
    record_problem = file_problem(record_file)
    if record_problem is not None:
        return f"has no trustworthy content record ({record_file.name} {record_problem})", ""
    try:
        record = json.loads(record_file.read_text(encoding="utf-8"))
        size, digest = int(record["size"]), str(record["sha256"])
        if record.get("key") != key or record.get("version") != RECORD_VERSION:
            raise ValueError("record of another library")
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return f"has an unreadable content record ({record_file.name})", ""
    actual = target.stat().st_size
    if actual != size:
        return f"is truncated or changed ({actual} bytes, {size} recorded)", ""
    actual_hash = file_sha256(target)
    if actual_hash != digest:
        return "does not match its recorded SHA-256", ""
    return None, actual_hash


def discard(path: Path) -> None:
    """Remove a file, link or folder at ``path`` (nothing if absent)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.is_symlink() or path.exists():
        path.unlink()


def install_library(built: Path, target: Path, key: str, name: str,
                    extra: dict[str, Any]) -> tuple[str, int]:
    """Move the library ``built`` to ``target`` (``0600``) and write its content record."""
    os.chmod(built, 0o600)
    digest, size = file_sha256(built), built.stat().st_size
    os.replace(built, target)
    record = {"version": RECORD_VERSION, "key": key, "name": name, "size": size,
              "sha256": digest, **extra}
    atomic_write_text(record_path(target), json.dumps(record, indent=1), mode=0o600)
    return digest, size
