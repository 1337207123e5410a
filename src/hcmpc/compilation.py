"""Compiled CasADi kernels, cached privately on disk and verified before every load.

A ground-floor module (it imports nothing of the solvers or transcriptions), so that
both the backends (:mod:`hcmpc.solvers`) and the transcriptions that compile kernels
(:mod:`hcmpc.transcription.sqp_kernels`) use it without importing upward.

A library is ``<cache>/kernels/<name>_<key>.so`` (see :mod:`hcmpc.cache` for
where ``<cache>`` is and its privacy checks) with ``key`` the first 16 hex
digits of ``sha256(source | compiler | flags | casadi version [| CPU])``,
and beside it a content record ``<name>_<key>.json`` holding the library's
size and SHA-256, written atomically after the library is moved into place.
Before a library is returned (and before :meth:`CompiledLibrary.function`
loads it) it must be a regular file owned by the current user, not writable
by others, and match its record; a missing, truncated, planted or otherwise
changed library is rebuilt, never loaded (loading a truncated shared object
kills the process with SIGBUS).

Every cache failure (the cache is a file, not private, read-only, the disk is
full, the compiler is missing or fails) is logged once as a one-line warning
and ``compile_library`` returns ``None``: the backend then uses interpreted
CasADi functions (same solutions, slower).

The compiler runs as a child in its own process group; SIGINT or SIGTERM
while it runs terminates the whole group and removes the build folder before
the interrupt propagates. Build folders left by a killed process are removed
by the next build (:func:`hcmpc.cache.remove_stale`). A cache miss is announced
with one log record marked ``notice`` ("compiling fatrop solver for N = 1000
(first use, cached afterwards)..."), which the CLI prints.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from hcmpc.cache import CacheUnavailable, file_problem, file_sha256, remove_stale
from hcmpc.cache import check_library as _check
from hcmpc.cache import discard as _discard
from hcmpc.cache import install_library as _install
from hcmpc.cache import record_path as _record_path
from hcmpc.cache import cache_dir as _private_dir
from hcmpc.exceptions import ConfigError
from hcmpc.interrupts import signals_as_interrupts

log = logging.getLogger("hcmpc.solvers.codegen")

#: flags passed to the C compiler. ``-march=native`` makes the quadrotor's fatrop step about
#: 18 % faster (AVX/FMA kernels); ``-O3`` adds nothing over ``-O2`` but compile time. A
#: library built with ``-march=native`` is keyed by the CPU as well (see :func:`compile_library`).
DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-march=native")
#: sub-folder of the cache holding compiled kernels
KERNELS = "kernels"
_BUILD_PREFIX = ".build-"
_NAME = re.compile(r"^hcmpc_(?P<kind>[a-z]+)_N(?P<N>\d+)_")
_WHAT = {"fatrop": "fatrop solver", "ipopt": "ipopt-compiled solver", "rti": "rti solver"}
#: libraries without a horizon in their name (shared by every horizon)
_SHARED_WHAT = {"hcmpc_sqp_kernels": "sqp solver kernels (shared by every horizon)",
                "hcmpc_check_kernels": "solution-check kernels (shared by every horizon)"}
_CHECK_PREFIX = "hcmpc_check_kernels_"


def cache_dir() -> Path:
    """The private folder of compiled kernels (``<cache>/kernels``), created ``0700``.

    Raises
    ------
    CacheUnavailable
        The folder cannot be created or is not private (one-line reason).
    """
    return _private_dir(KERNELS)


def find_compiler() -> str | None:
    """Path of a C compiler (``gcc``, then ``cc``), or ``None`` when there is none."""
    for name in ("gcc", "cc"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _cpu_id() -> str:
    """Identity of this CPU for cache keys of natively tuned code."""
    import platform

    ident = platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags", "Features")):
                    ident += "|" + line.split(":", 1)[1].strip()
    except OSError:
        ident += "|" + platform.processor()
    return ident


@dataclass(frozen=True)
class CompiledLibrary:
    """A compiled shared library of CasADi functions, verified against its record.

    Attributes
    ----------
    path : Path
        The ``.so`` file.
    compile_time : float
        Seconds spent in the compiler (0 on a cache hit).
    cache_hit : bool
    source_chars : int
        Size of the generated C code.
    sha256 : str
        The library's SHA-256 when it was verified or built.
    """

    path: Path
    compile_time: float
    cache_hit: bool
    source_chars: int
    sha256: str = ""

    def verify(self) -> None:
        """Check that the file is still private and has the recorded content.

        Raises
        ------
        CacheUnavailable
            The library changed since it was verified (one-line reason).
        """
        problem = file_problem(self.path)
        if problem is None and self.sha256 and file_sha256(self.path) != self.sha256:
            problem = "changed since it was verified"
        if problem is not None:
            raise CacheUnavailable(f"compiled library {self.path} {problem}; refusing to load it")

    def function(self, name: str) -> ca.Function:
        """Load the compiled function ``name`` (after :meth:`verify`)."""
        self.verify()
        return ca.external(name, str(self.path))


def describe_build(name: str) -> str:
    """What a library of that name is, for the one-line notice (``fatrop solver for N = 1000``)."""
    if name in _SHARED_WHAT:
        return _SHARED_WHAT[name]
    if name.startswith(_CHECK_PREFIX):  # the schedule's sets follow (hcmpc_check_kernels_X1_X2)
        sets = ", ".join(name[len(_CHECK_PREFIX):].split("_"))
        return f"solution-check kernels of the {sets} schedule (shared by every horizon)"
    match = _NAME.match(name)
    if match is None:
        return name
    kind = _WHAT.get(match["kind"], f"{match['kind']} kernels")
    return f"{kind} for N = {int(match['N'])}"


def _one_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower()]
    return (errors or lines or ["no output"])[0][:300]


def _kill_group(proc: subprocess.Popen) -> None:
    """Terminate the compiler and everything it started (``cc1``, ``as``, ``ld``)."""
    for sig, wait in ((signal.SIGTERM, 2.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _run_compiler(cmd: list[str]) -> tuple[int, str]:
    """Run ``cmd`` in its own process group; an interrupt kills the group and propagates."""
    with signals_as_interrupts():
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            _, err = proc.communicate()
        except BaseException:
            _kill_group(proc)
            raise
    return proc.returncode, err or ""


def _checked(target: Path, key: str) -> tuple[str | None, str]:
    """:func:`~hcmpc.cache.check_library` of ``target``, an unreadable file as its problem."""
    try:
        return _check(target, key)
    except OSError as err:
        return f"cannot be read ({err.strerror or err})", ""


def _check_flags(flags: Sequence[str]) -> tuple[str, ...]:
    if isinstance(flags, str) or not all(isinstance(f, str) for f in flags):
        raise ConfigError("solver.options.flags",
                          f"expected a list of compiler flags such as ['-O2'], got {flags!r}")
    return tuple(flags)


def compile_library(source: str, name: str, flags: Sequence[str] = DEFAULT_FLAGS,
                    compiler: str | None = None,
                    libraries: Sequence[str] = ()) -> CompiledLibrary | None:
    """Compile C ``source`` to a shared library, cached on disk and verified.

    Parameters
    ----------
    source : str
        C code (one translation unit).
    name : str
        Library name (``hcmpc_fatrop_N17_nx12_nu4``).
    flags : sequence of str
        Compiler flags; a library built with ``-march=native`` is keyed by the CPU.
    compiler : str, optional
        The compiler (default :func:`find_compiler`).
    libraries : sequence of str
        Linker inputs placed after the source (shared libraries by path, ``-Wl,...``
        options); part of the cache key.

    Returns
    -------
    CompiledLibrary or None
        A verified library: from the cache when its record matches, else
        freshly built (compiled to a private build folder, moved into place
        atomically, then recorded). ``None`` when there is no compiler, the
        compiler fails or the cache cannot be used; the reason is logged in
        one line and the caller falls back to interpreted functions.

    Raises
    ------
    ConfigError
        ``flags`` is a string or holds something other than strings.
    Interrupted
        SIGINT/SIGTERM during the compile (the compiler is terminated and the
        build folder removed first).
    """
    flags = _check_flags(flags)
    compiler = compiler or find_compiler()
    if compiler is None:
        log.info("no C compiler found (gcc/cc not on PATH): %s uses interpreted CasADi "
                 "functions, which are slower", name)
        return None
    libs = _check_flags(libraries)
    lib = _cached_or_built(source, name, flags, compiler, announce=True, libraries=libs)
    if lib == "retry":  # -march=native unsupported here: build without it
        log.info("compiling %s with -march=native failed; retrying without it", name)
        rest = tuple(f for f in flags if f != "-march=native")
        lib = _cached_or_built(source, name, rest, compiler, announce=False, libraries=libs)
    return lib if isinstance(lib, CompiledLibrary) else None


def _cached_or_built(source: str, name: str, flags: tuple[str, ...], compiler: str,
                     announce: bool, libraries: tuple[str, ...] = ()) -> CompiledLibrary | str | None:
    parts = [source, os.path.basename(compiler), " ".join(flags), ca.CasadiMeta.version()]
    if libraries:
        parts.append(" ".join(libraries))
    if "-march=native" in flags:
        parts.append(_cpu_id())  # native code must not be reused on another CPU
    key = hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]
    try:
        directory = cache_dir()
    except CacheUnavailable as err:
        log.warning("%s; %s uses interpreted CasADi functions (slower)", err, describe_build(name))
        return None
    target = directory / f"{name}_{key}.so"
    problem, digest = _checked(target, key)
    if problem is None:
        return CompiledLibrary(target, 0.0, True, len(source), digest)
    for stale in (target, _record_path(target)):  # whatever sits there now (file, link, folder)
        try:
            _discard(stale)
        except OSError as err:  # one warning: the library is neither used nor rebuilt
            bad = f"cached library {target} {problem} and " if problem != "missing" else ""
            log.warning("%scannot remove %s (%s); %s uses interpreted CasADi functions (slower)",
                        bad, stale, err.strerror or err, describe_build(name))
            return None
    if problem != "missing":
        log.warning("cached library %s %s; rebuilding it", target, problem)
    remove_stale(directory)
    if announce:
        why = "first use, cached afterwards" if problem == "missing" else "replacing the cached one"
        log.info("compiling %s (%s)...", describe_build(name), why, extra={"notice": True})
    try:
        return _build(source, name, flags, compiler, target, key, libraries)
    except OSError as err:
        log.warning("cannot write the kernel cache %s (%s); %s uses interpreted CasADi functions "
                    "(slower)", directory, err.strerror or err, describe_build(name))
        return None


def _build(source: str, name: str, flags: tuple[str, ...], compiler: str, target: Path,
           key: str, libraries: tuple[str, ...] = ()) -> CompiledLibrary | str | None:
    """Compile into a private build folder, move into place, record; ``"retry"``: drop -march."""
    start = time.perf_counter()
    prefix = f"{_BUILD_PREFIX}{os.getpid()}-"
    with tempfile.TemporaryDirectory(prefix=prefix, dir=target.parent) as tmp:
        c_file = Path(tmp) / f"{name}.c"
        fd = os.open(c_file, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(source)
        so_tmp = Path(tmp) / f"{name}.so"
        cmd = [compiler, "-shared", "-fPIC", *flags, str(c_file), "-o", str(so_tmp),
               *libraries, "-lm"]
        try:
            code, err = _run_compiler(cmd)
        except OSError as exc:
            code, err = -1, str(exc)
        if code != 0:
            if "-march=native" in flags:
                return "retry"
            log.debug("compiler output for %s:\n%s", name, err[-4000:])
            log.warning("compiling %s failed (%s: %s); using interpreted CasADi functions "
                        "(slower)", name, " ".join([os.path.basename(compiler), *flags]),
                        _one_line(err))
            return None
        digest, size = _install(so_tmp, target, key, name,
                                {"flags": list(flags), "casadi": ca.CasadiMeta.version()})
    elapsed = time.perf_counter() - start
    log.info("compiled %s in %.1f s (%d kB of C) -> %s", name, elapsed, len(source) // 1000,
             target)
    return CompiledLibrary(target, elapsed, False, len(source), digest)


def verified_library(kind: str, name: str, key: str, build: Callable[[Path], Path],
                     extra: dict[str, Any] | None = None) -> CompiledLibrary:
    """``<cache>/<kind>/<name>_<key>.so`` under the kernel cache's checks, built on a miss.

    The library a caller loads itself (the ``export-c`` backend's): the same
    owner, mode, link and recorded-size and SHA-256 checks as the kernels
    (a truncated, planted, replaced, group-writable or linked library is
    removed and rebuilt, never returned), built by ``build(folder)`` into a
    private build folder (it returns the built file's path), moved into place
    and recorded. Call :meth:`CompiledLibrary.verify` again right before loading.

    Raises
    ------
    CacheUnavailable
        The cache folder is not private, or the stale entry cannot be removed.
    """
    directory = _private_dir(kind)
    target = directory / f"{name}_{key}.so"
    problem, digest = _checked(target, key)
    if problem is None:
        return CompiledLibrary(target, 0.0, True, 0, digest)
    if problem != "missing":
        log.warning("cached library %s %s; rebuilding it", target, problem)
    try:
        for stale in (target, _record_path(target)):
            _discard(stale)
        remove_stale(directory)
        start = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix=f"{_BUILD_PREFIX}{os.getpid()}-",
                                         dir=directory) as tmp:
            digest, _ = _install(build(Path(tmp)), target, key, name, extra or {})
    except OSError as err:
        raise CacheUnavailable(f"cannot write the library cache {directory} "
                               f"({err.strerror or err})") from err
    return CompiledLibrary(target, time.perf_counter() - start, False, 0, digest)
