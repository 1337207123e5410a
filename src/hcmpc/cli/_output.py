"""One JSON style for every command.

The JSON conversion itself is :mod:`hcmpc._json` (re-exported here). Files
are written atomically (:mod:`hcmpc._io`); a result that cannot be written
where asked goes elsewhere (:func:`save_json`), never nowhere without saying so.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

from hcmpc._display import fmt
from hcmpc._io import atomic_write_text
from hcmpc._json import dumps, finalize, json_ready
from hcmpc.exceptions import ConfigError, HCMPCError

__all__ = ["check_out_path", "dumps", "finalize", "fmt", "json_ready", "save_json", "write_json"]


def write_json(path: str | Path, payload: Any) -> Path:
    """Write ``payload`` to ``path`` atomically (folders created); failures name the file."""
    path = Path(path)
    try:
        atomic_write_text(path, dumps(payload) + "\n")
    except OSError as err:
        blocker = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        why = f"{str(blocker)!r} is a file, not a folder" if blocker is not None \
            else (err.strerror or str(err))
        raise HCMPCError(f"cannot write {str(path)!r}: {why}") from err
    return path


def save_json(path: str | Path, payload: Any, what: str = "result") -> tuple[Path | None, str]:
    """Write ``payload`` atomically without ever losing it; for results already computed.

    When ``path`` cannot be written (read-only folder, full disk, a folder in
    the way) the payload goes to a fresh file in the system's temporary
    folder instead. Nothing is raised.

    Returns
    -------
    (Path or None, str)
        Where the payload was written (None: nowhere) and a one-line note
        for stderr (empty when ``path`` itself was written).
    """
    path = Path(path)
    try:
        return write_json(path, payload), ""
    except HCMPCError as err:
        first = str(err)
    try:
        fd, name = tempfile.mkstemp(prefix="hcmpc-", suffix=f"-{path.name}")
        os.close(fd)
        fallback = write_json(name, payload)
    except (HCMPCError, OSError) as err:
        return None, (f"{first}; the {what} could not be saved elsewhere either ({err}); "
                      "rerun with --json to print it")
    return fallback, f"{first}; the {what} was written to {fallback} instead"


def check_out_path(out: str | Path | None, inputs: dict[str, str | Path],
                   flag: str = "--out") -> None:
    """Refuse an output path that is one of the command's inputs (it would be overwritten).

    Raises
    ------
    ConfigError
        ``out`` names the same file as an input.
    """
    if out is None:
        return
    target = Path(out).expanduser()
    for label, given in inputs.items():
        source = Path(given).expanduser()
        try:
            same = target.exists() and source.exists() and os.path.samefile(target, source)
        except OSError:
            same = False
        if same or target.resolve() == source.resolve():
            raise ConfigError(flag, f"{str(out)!r} is the {label} ({source}); writing there would "
                                    "overwrite it; choose another output file")
        if target.is_dir():
            raise ConfigError(flag, f"{str(out)!r} is a directory; give a file name")


class ProgressBar:
    """``progress(message, fraction)`` callback drawing on stderr (CLI layer only).

    On a terminal the bar is redrawn in place; otherwise one line is written
    each time another tenth of the work is done.
    """

    def __init__(self, label: str, width: int = 30) -> None:
        import sys

        self.label = label
        self.width = width
        self.stream = sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._tenth = -1
        self._drawn = False

    def __call__(self, message: str, fraction: float) -> None:
        frac = min(max(float(fraction), 0.0), 1.0) if math.isfinite(float(fraction)) else 0.0
        if self.tty:
            filled = round(frac * self.width)
            bar = "#" * filled + "-" * (self.width - filled)
            text = f"\r{self.label} [{bar}] {100 * frac:5.1f}% {message}"[: 160]
            self.stream.write(text.ljust(100))
            self.stream.flush()
            self._drawn = True
        elif int(10 * frac) > self._tenth:
            self._tenth = int(10 * frac)
            self.stream.write(f"hcmpc: {self.label}: {100 * frac:3.0f}% {message}\n")

    def close(self) -> None:
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
