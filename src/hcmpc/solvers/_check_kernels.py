"""Compiled stage functions of the solution check (:mod:`hcmpc.solvers.verify`).

The check of a nonlinear problem evaluates, per schedule segment, one stage function
``(x_{j-1}, x_j, u_{j-1}) -> (gap, rows, cost)``. Backends that compile anyway (``sqp``)
ask for these to be compiled: one C loop over the stages of a segment, in a library that
depends on the stage functions only, so every horizon of a problem family shares it.
"""

from __future__ import annotations

import re
from typing import Any, ClassVar

import numpy as np


class NativeStages:
    """The stage functions of a :class:`_CasadiEvaluator`, compiled with a loop over stages.

    One C call per schedule segment evaluates the segment's stages into the
    evaluator's arrays (column-major CasADi outputs are C-order rows). The
    source depends on the stage functions only, not on the horizon.
    """

    def __init__(self, dll: Any, segments: list[tuple[int, int]]) -> None:
        self._run = dll.hc_check_run
        self._segments = segments

    #: loaded libraries by the identities of the problem parts they were generated from
    #: (the parts are kept with them, so an identity is never reused while cached)
    _LOADED: ClassVar[dict[tuple, tuple[tuple, Any]]] = {}

    @classmethod
    def build(cls, stages: list, segments: list[tuple[int, int]], nx: int, nu: int,
              R: int, parts: tuple = (), sets: tuple[str, ...] = ()) -> NativeStages | None:
        key = (nx, nu, R, *map(id, parts))
        found = cls._LOADED.get(key) if parts else None
        if found is not None and all(a is b for a, b in zip(found[0], parts)):
            return cls(found[1], segments)
        dll = cls._load(stages, nx, nu, R, sets)
        if dll is not None and parts:
            cls._LOADED[key] = (parts, dll)
        return None if dll is None else cls(dll, segments)

    @staticmethod
    def _load(stages: list, nx: int, nu: int, R: int, sets: tuple[str, ...] = ()) -> Any:
        import ctypes

        from hcmpc.compilation import DEFAULT_FLAGS, compile_library
        from hcmpc.solvers.codegen import generate_source

        sz_iw = max(int(f.sz_iw()) for f in stages) + 1
        sz_w = max(int(f.sz_w()) for f in stages) + 1
        table = ", ".join(f.name() for f in stages)
        source = generate_source(stages, "hcmpc_check_kernels") + f"""
typedef int (*hc_stage_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
static hc_stage_t HC_STAGES[] = {{{table}}};
CASADI_SYMBOL_EXPORT int hc_check_run(int seg, int a, int L, const double *X, const double *U,
                                      double *D, double *G, double *C) {{
  const casadi_real *arg[3]; casadi_real *res[3]; casadi_int iw[{sz_iw}]; casadi_real w[{sz_w}];
  for (int j = 0; j < L; j++) {{
    int k = a - 1 + j;
    arg[0] = X + k * {nx}; arg[1] = X + (k + 1) * {nx}; arg[2] = U + k * {nu};
    res[0] = D + (k + 1) * {nx}; res[1] = G + k * {R}; res[2] = C + k;
    if (HC_STAGES[seg](arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""
        # the schedule's sets in the name: the notices of two families' kernels differ
        name = "_".join(["hcmpc_check_kernels", *(re.sub(r"[^A-Za-z0-9]", "", s) or "X"
                                                   for s in sets)])
        lib = compile_library(source, name, DEFAULT_FLAGS)
        if lib is None:
            return None
        lib.verify()
        dll = ctypes.CDLL(str(lib.path))
        dll.hc_check_run.restype = ctypes.c_int
        dll.hc_check_run.argtypes = [ctypes.c_int] * 3 + [ctypes.c_void_p] * 5
        return dll

    def __call__(self, X: np.ndarray, U: np.ndarray, D: np.ndarray, G: np.ndarray,
                 C: np.ndarray) -> None:
        ptrs = (X.ctypes.data, U.ctypes.data, D.ctypes.data, G.ctypes.data, C.ctypes.data)
        for i, (a, L) in enumerate(self._segments):
            if self._run(i, a, L, *ptrs):
                D.fill(np.nan)  # an evaluation error: the check fails
                return
