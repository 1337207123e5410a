"""Keyed digests of stored records: what hcmpc reads back, it first verifies.

Every record of a store (:mod:`hcmpc.execution.store`: certification checkpoints,
sweep rows) carries ``"mac"``, an HMAC-SHA256 of the record (all its other fields)
and of the run it belongs to, under a secret key kept in hcmpc's private cache
folder (:func:`hcmpc.cache.cache_dir`, ``$HCMPC_CACHE_DIR``): the file
``keys/store.key``, created ``0600`` in folders created ``0700``. A record whose
digest does not verify (edited by hand, moved to another run's section, written
with another key or before keyed digests existed) is not trusted: it is computed
again.

The key is trusted only when it is a regular file of the current user that no
other user can read or write (:func:`key_problem`). Otherwise (a missing cache
folder that cannot be created, a key readable by others, a link, garbage) this
process signs with a random key of its own, held in memory only, and says so
once: its records are kept in the store, but no later run trusts them, and no
record already in a store is trusted by it.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import logging
import os
import secrets
from pathlib import Path
from typing import Any

from hcmpc.cache import FILE_MODE, CacheUnavailable, cache_dir, cache_root, file_problem

log = logging.getLogger(__name__)
#: the key file, under the cache root
KEY_PARTS = ("keys", "store.key")
#: the field of a record that holds its digest
MAC = "mac"
_KEY_BYTES = 32
#: per cache root: the key in use and, if it is not the stored one, why
_KEYS: dict[Path, bytes] = {}


def key_path() -> Path:
    """Where the key of this user's stores lives (``$HCMPC_CACHE_DIR/keys/store.key``)."""
    return cache_root().joinpath(*KEY_PARTS)


def key_problem(path: Path) -> str | None:
    """Why the key file at ``path`` must not be trusted, or None when it is private and ours."""
    why = file_problem(path, secret=True)
    if why == "missing":
        return "is missing"
    if why and why.startswith("can be read"):
        return why + ", so they could sign records"
    return why


def _read(path: Path) -> bytes:
    """The key stored at ``path``; raises ``ValueError``/``OSError`` when it is not one."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as handle:
        text = handle.read(4 * _KEY_BYTES).decode("ascii").strip()
    key = bytes.fromhex(text)
    if len(key) != _KEY_BYTES:
        raise ValueError(f"{len(key)} bytes, not {_KEY_BYTES}")
    return key


def _create(path: Path) -> None:
    """Write a fresh key at ``path`` unless one appears there first (atomic, ``0600``)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                 FILE_MODE)
    try:
        os.fchmod(fd, FILE_MODE)  # os.open's mode is filtered by the umask
        os.write(fd, secrets.token_hex(_KEY_BYTES).encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)
    try:
        os.link(tmp, path)  # fails if another process created the key meanwhile: theirs wins
    except FileExistsError:
        pass
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def store_key() -> bytes:
    """The key of this user's stores: read from the cache, created there when missing.

    When it cannot be used safely, a random key of this process (one warning):
    records it signs are never trusted by a later run.
    """
    root = cache_root()
    if root in _KEYS:
        return _KEYS[root]
    path = key_path()
    try:
        cache_dir(*KEY_PARTS[:-1])
        if key_problem(path) == "is missing":
            _create(path)
        why = key_problem(path)
        key = _read(path) if why is None else None
    except CacheUnavailable as err:
        why, key = f"cannot be kept ({err})", None
    except (OSError, ValueError, UnicodeDecodeError) as err:
        why, key = f"does not hold a key ({err})", None
    if key is None:
        log.warning("the key of hcmpc's stores %s %s; stored checkpoint and sweep records are "
                    "not trusted (they are computed again) and those of this run are signed "
                    "with a key of this process only", path, why)
        key = secrets.token_bytes(_KEY_BYTES)
    _KEYS[root] = key
    return key


def forget_keys() -> None:
    """Drop the keys this process holds (the next use reads the key file again)."""
    _KEYS.clear()


def _message(record: dict[str, Any], run: str | None) -> bytes:
    """The signed bytes: ``[run, record]`` as canonical JSON (what reading the line gives back).

    The record goes through JSON once first, so that what is signed when writing (tuples,
    numpy scalars, integer keys) is exactly what is verified after reading.
    """
    body = json.loads(json.dumps({k: v for k, v in record.items() if k != MAC},
                                 allow_nan=False))
    return json.dumps([run, body], sort_keys=True, separators=(",", ":"),
                      allow_nan=False).encode("utf-8")


def sign(record: dict[str, Any], run: str | None) -> str:
    """The digest of ``record`` (its fields but ``"mac"``) as a record of run ``run``."""
    return hmac.new(store_key(), _message(record, run), hashlib.sha256).hexdigest()


def verify(record: dict[str, Any], run: str | None) -> bool:
    """Whether ``record`` carries the digest :func:`sign` gives it for run ``run``."""
    mac = record.get(MAC)
    if not isinstance(mac, str):
        return False
    try:
        expected = sign(record, run)
    except (TypeError, ValueError):  # not JSON-ready data (a NaN, say): never signed by us
        return False
    return hmac.compare_digest(mac, expected)
