"""The files a sweep's ``out`` names, the same for :func:`hcmpc.sweep.sweep` and ``hcmpc sweep``.

``out`` ending in ``.jsonl`` is the JSON-lines row store itself (one row per
line, appended as rows finish). Any other name (``sweep.json``) is one JSON
document, written atomically when the sweep ends or is interrupted (then
marked ``"partial": true``), while its rows stream to the store beside it,
``FILE`` + :data:`STORE_SUFFIX` (none beside a device or FIFO). Rerunning the same sweep reuses the rows
of that store.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hcmpc._io import STREAM, atomic_write_text, output_kind
from hcmpc._json import dumps, finalize
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.interrupts import Interrupted, mark_partial
from hcmpc.sweep.result import SweepResult

#: suffix of the JSON-lines store, and of the store beside a JSON document ``out``
STORE_SUFFIX = ".rows.jsonl"
#: the ``certificates`` entry of a document: computed, or skipped (``certify=False``)
CERTIFICATES = {True: "computed", False: "skipped (--no-certify)"}


def outputs(out: str | Path | None, field: str = "out") -> tuple[Path | None, Path | None]:
    """``(JSON document, JSON-lines store)`` of ``out`` (either may be ``None``).

    Raises
    ------
    ConfigError
        ``out`` is a directory (named ``field``).
    """
    if out is None:
        return None, None
    path = Path(out)
    if path.is_dir():
        raise ConfigError(field, f"{str(out)!r} is a directory; give a file name")
    if path.suffix == ".jsonl":
        return None, path
    try:
        stream = output_kind(path)[0] == STREAM
    except OSError:
        stream = False
    if stream:  # /dev/null, /dev/stdout, a FIFO: no row store beside it (none in /dev)
        return path, None
    return path, path.with_name(path.name + STORE_SUFFIX)


def document(result: SweepResult, *, backend: str | None, certified: bool,
             invariance: Mapping[str, Any] | None, stop: Interrupted | None = None,
             rows: bool = True, settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The JSON object of a sweep (what ``hcmpc sweep --json`` prints, and ``rows`` with it).

    Parameters
    ----------
    result : SweepResult
    backend : str or None
        The backend of the rows (the first row's that has one, else this).
    certified : bool
        Whether certificates were computed.
    invariance : mapping or None
        The Assumption 2 check (:meth:`hcmpc.checks.InvarianceCheck.to_dict`).
    stop : Interrupted, optional
        The interruption that ended the sweep (the object is marked partial).
    rows : bool
        Include every row in full (``rows``), as the document file does.
    settings : mapping, optional
        The settings every row ran with (:meth:`hcmpc.runspec.RunSpec.settings_dict`),
        under ``"settings"``.
    """
    used = next((r.backend for r in result.rows if r.backend), backend)
    payload = finalize({"command": "sweep", "config": result.source, "backend": used,
                        "certificates": CERTIFICATES[certified], "invariance": invariance,
                        **result.to_dict()})
    if settings is not None:
        payload["settings"] = dict(settings)
    payload = mark_partial(payload, stop, f"{len(result.rows)} of {result.total} rows")
    if rows:
        payload["rows"] = finalize({"rows": [r.to_dict() for r in result.rows]})["rows"]
    return payload


def write_document(path: str | Path, payload: Mapping[str, Any]) -> Path:
    """Write the document atomically (folders created).

    Raises
    ------
    HCMPCError
        It cannot be written; the message names the file and the store that keeps the rows.
    """
    path = Path(path)
    try:
        return atomic_write_text(path, dumps(payload) + "\n")
    except OSError as err:
        raise HCMPCError(f"cannot write {str(path)!r}: {err.strerror or err}; the rows are kept "
                         f"in {str(outputs(path)[1])!r} (rerunning reuses them)") from err
