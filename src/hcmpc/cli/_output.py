"""One JSON style for every command.

The JSON conversion itself is :mod:`hcmpc._json` (re-exported here). Files
are written atomically (:mod:`hcmpc._io`); a result that cannot be written
where asked goes elsewhere (:func:`save_json`), never nowhere without saying so.
"""

from __future__ import annotations

import errno
import importlib.machinery
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcmpc._display import fmt
from hcmpc._io import STREAM, atomic_write_text, output_kind
from hcmpc._json import dumps, finalize, json_ready
from hcmpc.exceptions import ConfigError, HCMPCError

#: names of files Python may import as modules (``.py``, ``.pyc``, extension modules)
MODULE_SUFFIXES = tuple(importlib.machinery.all_suffixes())

__all__ = ["Saved", "check_out_path", "check_outputs", "dumps", "finalize", "fmt", "json_ready", "save_json", "write_json"]


def write_json(path: str | Path, payload: Any) -> Path:
    """Write ``payload`` to ``path`` (:func:`hcmpc._io.atomic_write`); failures name the file."""
    path = Path(path)
    try:
        atomic_write_text(path, dumps(payload) + "\n")
    except OSError as err:
        blocker = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        why = f"{str(blocker)!r} is a file, not a folder" if blocker is not None \
            else (err.strerror or str(err))
        raise HCMPCError(f"cannot write {str(path)!r}: {why}") from err
    return path


@dataclass(frozen=True)
class Saved:
    """Where :func:`save_json` put a result.

    Attributes
    ----------
    path : Path or None
        The file written (the one asked for, or the fallback), None: nowhere.
    note : str
        One line for stderr; empty when the path asked for was written.
    failed : bool
        The output asked for is a device or a FIFO (``/dev/full``) that
        refused the data; no fallback file is made (the result is printed
        on stdout) and the command exits nonzero.
    """

    path: Path | None
    note: str = ""
    failed: bool = False


def save_json(path: str | Path, payload: Any, what: str = "result") -> Saved:
    """Write ``payload`` without ever losing it; for results already computed.

    When the regular file ``path`` cannot be written (read-only folder, full
    disk, a folder in the way) the payload goes to a fresh file in the
    system's temporary folder instead. A device or FIFO that fails
    (``/dev/full``) gets no fallback: the command prints the result anyway.
    Nothing is raised.
    """
    path = Path(path)
    try:
        return Saved(write_json(path, payload))
    except HCMPCError as err:
        first = str(err)
    try:
        stream = output_kind(path)[0] == STREAM
    except OSError:
        stream = False
    if stream:
        return Saved(None, f"{first}; the {what} is printed on stdout only", failed=True)
    try:
        fd, name = tempfile.mkstemp(prefix="hcmpc-", suffix=f"-{path.name}")
        os.close(fd)
        fallback = write_json(name, payload)
    except (HCMPCError, OSError) as err:
        return Saved(None, f"{first}; the {what} could not be saved elsewhere either ({err}); "
                           "rerun with --json to print it")
    return Saved(fallback, f"{first}; the {what} was written to {fallback} instead")


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists() and os.path.samefile(a, b):
            return True
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _module_folder(target: Path, code_dirs: Sequence[Path]) -> Path | None:
    """The folder of ``code_dirs`` that holds ``target``, when ``target`` is a module file."""
    if not any(target.name.endswith(suffix) for suffix in MODULE_SUFFIXES):
        return None
    holders = [Path(d).resolve() for d in code_dirs if target.is_relative_to(Path(d).resolve())]
    return max(holders, key=lambda d: len(d.parts)) if holders else None  # the innermost


def check_outputs(outputs: Mapping[str, str | Path | None], inputs: Mapping[str, str | Path],
                  code_dirs: Sequence[Path] = ()) -> None:
    """Refuse output paths that would overwrite an input, code, or another output.

    Parameters
    ----------
    outputs : mapping
        Flag (``"--out"``, ``"--plot"``) -> the path given (None: not given).
    inputs : mapping
        What each input is (``"config file"``) -> its path.
    code_dirs : sequence of Path
        Folders the run's code references load modules from (the config's
        own folder, ``--code-dir``): no module file (``.py``, ``.pyc``,
        extension modules) may be written there, existing or new.

    Raises
    ------
    ConfigError
        Naming the flag: the path is an input, a module file in a code
        folder, the path of an earlier flag, a folder, or cannot be written
        to at all (a block device, a socket).
    """
    seen: dict[Path, str] = {}
    for flag, out in outputs.items():
        if out is None:
            continue
        given = Path(out).expanduser()
        try:
            kind, target = output_kind(given)
        except OSError as err:
            if err.errno in (errno.EISDIR, errno.EINVAL, errno.ENOENT):  # never writable
                raise ConfigError(flag, f"{str(out)!r} {err.strerror}") from err
            continue  # unreachable now (a file in the way): the result goes to a fallback
        if kind == STREAM:
            continue
        for label, source in inputs.items():
            if _same_file(target, Path(source).expanduser()):
                raise ConfigError(flag, f"{str(out)!r} is the {label} ({source}); writing there "
                                        "would overwrite it; choose another output file")
        folder = _module_folder(target, code_dirs)
        if folder is not None:
            raise ConfigError(flag, f"{str(out)!r} is a Python module file in {folder}, where "
                                    "this run's code references load code from; choose another "
                                    "output file")
        if target in seen:
            raise ConfigError(flag, f"{str(out)!r} is also the {seen[target]} output; give each "
                                    "output its own file")
        seen[target] = flag


def check_out_path(out: str | Path | None, inputs: dict[str, str | Path],
                   flag: str = "--out") -> None:
    """:func:`check_outputs` for one output path (no code folders)."""
    check_outputs({flag: out}, inputs)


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
