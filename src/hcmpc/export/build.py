"""Compile an exported controller with the system's C compiler and call it through ``ctypes``.

:func:`compile_library` builds ``lib<name>.so`` from the export's sources with the
flags the export's ``Makefile`` uses (:data:`~hcmpc.export.csource.CFLAGS`);
:class:`CompiledController` loads it and calls ``hcmpc_step``.
"""

from __future__ import annotations

import ctypes
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hcmpc.compilation import find_compiler
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.export.csource import CFLAGS, CONTROLLER_FILES, LIB_NAME, SOLVER_FILES
from hcmpc.export.status import decode
from hcmpc.solution import Status

#: seconds the compiler may take
COMPILE_TIMEOUT = 300.0


class _Info(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("iterations", ctypes.c_int),
                ("value", ctypes.c_double)]


@dataclass(frozen=True)
class StepResult:
    """One call of the exported ``hcmpc_step``.

    Attributes
    ----------
    status : Status or str
        The decoded status (``"invalid_state"`` for a non-finite state).
    u : ndarray of shape (nu,) or None
        The first optimal input; ``None`` unless the status is optimal.
    iterations : int
    value : float or None
        ``V(x)``; ``None`` unless optimal.
    """

    status: Status | str
    u: np.ndarray | None
    iterations: int
    value: float | None

    @property
    def success(self) -> bool:
        return self.status is Status.OPTIMAL


def library_path(folder: Path) -> Path:
    """Where :func:`compile_library` puts the shared library of the export in ``folder``."""
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    return folder / f"lib{LIB_NAME}{suffix}"


def compile_library(folder: str | Path, compiler: str | None = None,
                    sources: tuple[str, ...] | None = None) -> Path:
    """Compile the export in ``folder`` into a shared library; returns its path.

    ``sources`` are the C files (default: the linear export's).

    Raises
    ------
    ConfigError
        (field ``compiler``) when no C compiler is found.
    HCMPCError
        When compilation fails (the compiler's first lines of output are quoted).
    """
    folder = Path(folder)
    cc = compiler or find_compiler()
    if not cc:
        raise ConfigError("compiler", "no C compiler found (set CC or install cc/gcc/clang); "
                          "the export's sources are written but cannot be verified")
    names = sources or (*CONTROLLER_FILES, *SOLVER_FILES)
    files = [str(folder / f) for f in names if f.endswith(".c")]
    out = library_path(folder)
    cmd = [cc, *CFLAGS, "-shared", "-o", str(out), *files, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT,
                              check=False)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise HCMPCError(f"compiling the exported controller failed: {err}") from err
    if proc.returncode != 0:
        lines = " ".join((proc.stderr or proc.stdout).split())[:400]
        raise HCMPCError(f"compiling the exported controller failed ({cc}, exit "
                         f"{proc.returncode}): {lines}")
    return out


class CompiledController:
    """The exported ``hcmpc_step`` of a compiled library, called through ``ctypes``.

    Parameters
    ----------
    path : str or Path
        The shared library (:func:`compile_library`).
    nx, nu : int
        Its dimensions (``HCMPC_NX``, ``HCMPC_NU``).
    nz : int
        Its QP's variables (``HCMPC_NZ``; only :meth:`raw_solve_z` needs them).
    """

    def __init__(self, path: str | Path, nx: int, nu: int, nz: int = 0) -> None:
        self.path = Path(path)
        self.nx, self.nu, self.nz = nx, nu, nz
        self._lib = ctypes.CDLL(str(self.path))
        pointer = ctypes.POINTER(ctypes.c_double)
        self._step = self._lib.hcmpc_step
        self._solve_z = getattr(self._lib, "hcmpc_solve_z", None)  # the linear export's only
        for fn in (self._step, self._solve_z):
            if fn is None:
                continue
            fn.argtypes = [pointer, pointer, ctypes.POINTER(_Info)]
            fn.restype = ctypes.c_int
        self._x, self._u, self._z = np.zeros(nx), np.zeros(nu), np.zeros(max(nz, 1))
        self._info = _Info()
        self._xp = self._x.ctypes.data_as(pointer)
        self._up = self._u.ctypes.data_as(pointer)
        self._zp = self._z.ctypes.data_as(pointer)
        self._infop = ctypes.byref(self._info)

    def raw_solve_z(self, x: np.ndarray) -> int:
        """Call ``hcmpc_solve_z`` at ``x``; the solution is left in :attr:`last_z`."""
        self._x[:] = x
        return int(self._solve_z(self._xp, self._zp, self._infop))

    @property
    def last_z(self) -> np.ndarray:
        """The buffer ``hcmpc_solve_z`` writes (``nz`` entries)."""
        return self._z[: self.nz]

    @property
    def last_info(self) -> tuple[int, float]:
        """Iterations and value of the last call."""
        return int(self._info.iterations), float(self._info.value)

    def raw_step(self, x: np.ndarray) -> int:
        """Call ``hcmpc_step`` at ``x``; the input is left in :attr:`last_input` (no copies)."""
        self._x[:] = x
        return int(self._step(self._xp, self._up, self._infop))

    @property
    def last_input(self) -> np.ndarray:
        """The input buffer ``hcmpc_step`` writes (valid after an optimal :meth:`raw_step`)."""
        return self._u

    def step(self, x: np.ndarray) -> StepResult:
        """``hcmpc_step`` at ``x``, decoded."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.nx:
            raise ConfigError("x0", f"expected {self.nx} entries, got {x.size}")
        status = decode(self.raw_step(x))
        ok = status is Status.OPTIMAL
        return StepResult(status=status, u=self._u.copy() if ok else None,
                          iterations=int(self._info.iterations),
                          value=float(self._info.value) if ok else None)


class SQPController(CompiledController):
    """The exported nonlinear controller (``hcmpc_step`` with its warm start), via ``ctypes``.

    Parameters
    ----------
    path : str or Path
    nx, nu, N : int
        ``HCMPC_NX``, ``HCMPC_NU``, ``HCMPC_N``.
    """

    def __init__(self, path: str | Path, nx: int, nu: int, N: int) -> None:
        super().__init__(path, nx, nu)
        self.N = N
        self._lib.hcmpc_reset.restype = None
        self._lib.hcmpc_reset.argtypes = []
        self._lib.hcmpc_set_limits.restype = ctypes.c_int
        self._lib.hcmpc_set_limits.argtypes = [ctypes.c_int, ctypes.c_double]
        pointer = ctypes.POINTER(ctypes.c_double)
        self._lib.hcmpc_prediction.restype = ctypes.c_int
        self._lib.hcmpc_prediction.argtypes = [pointer, pointer]

    def reset(self) -> None:
        """Forget the warm start (``hcmpc_reset``): the next step starts cold."""
        self._lib.hcmpc_reset()

    def set_limits(self, max_iter: int, time_budget: float) -> None:
        """``hcmpc_set_limits``: the iteration cap and the time budget in seconds (0: none).

        Raises
        ------
        ConfigError
            The C side refused the values (negative or not finite).
        """
        if self._lib.hcmpc_set_limits(int(max_iter), float(time_budget)) != 0:
            raise ConfigError("time_budget", f"hcmpc_set_limits refused max_iter = {max_iter}, "
                              f"time_budget = {time_budget} (negative or not finite)")

    def prediction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last optimal prediction ``(states (N+1, nx), inputs (N, nu))``, or None."""
        X, U = np.zeros((self.N + 1, self.nx)), np.zeros((self.N, self.nu))
        pointer = ctypes.POINTER(ctypes.c_double)
        if self._lib.hcmpc_prediction(X.ctypes.data_as(pointer), U.ctypes.data_as(pointer)):
            return None
        return X, U
