"""``export-c``: an opt-in backend that solves each QP with the exported C library.

The problem's condensed QP is exported (:mod:`hcmpc.export.data`), compiled once into
hcmpc's cache (keyed by the data's SHA-256) and called through ``ctypes``
(``hcmpc_solve_z``); the predicted inputs and states come from the prediction maps
of the condensed QP, as for ``daqp``, and :meth:`BuiltSolver.solve` checks them.
The solver starts cold at every call (warm starts are not read).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

from hcmpc.cache import cache_dir
from hcmpc.compilation import find_compiler
from hcmpc.export.build import CompiledController, compile_library, library_path
from hcmpc.export.csource import write_sources
from hcmpc.export.data import qp_data
from hcmpc.export.status import C_CODES, decode
from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Solution, Status
from hcmpc.solvers.base import Backend, BuiltSolver
from hcmpc.solvers.daqp_ import OPTIONS as DAQP_OPTIONS
from hcmpc.solvers.daqp_ import DaqpSolver
from hcmpc.transcription.condensed import condense

#: the backend's name
NAME = "export-c"
#: its options (the condensing choice of ``daqp``)
OPTIONS = {"prestabilise": DAQP_OPTIONS["prestabilise"]}
#: the exported library's status codes
STATUS_MAP = {code: status for status, code in C_CODES.items()}


def cached_library(data: Any) -> Path:
    """The compiled library of ``data`` in hcmpc's cache (built on a miss)."""
    from hcmpc.export.api import data_hash

    key = data_hash(data)[:32]
    folder = cache_dir("export")
    final = folder / f"{key}{library_path(folder).suffix}"
    if not final.exists():
        with tempfile.TemporaryDirectory(dir=folder, prefix=f".{key}-") as tmp:
            write_sources(Path(tmp), data, f"hcmpc {NAME} backend, data sha256 {key}")
            os.replace(compile_library(tmp), final)
    return final


class ExportedSolver(BuiltSolver):
    """The condensed QP solved by its exported C library (see the module docstring)."""

    backend_name = NAME
    tolerances = DaqpSolver.tolerances

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None) -> None:
        self.problem = problem
        self.qp = qp = condense(problem, prestabilise)
        self.data = qp_data(qp, problem.name)
        self.library = CompiledController(cached_library(self.data), problem.nx, problem.nu,
                                          qp.n_var)
        upper = sla.cholesky(qp.H, lower=False)
        R_inv = sla.solve_triangular(upper, np.eye(qp.n_var), lower=False)
        Hinv_F = R_inv @ (R_inv.T @ qp.F)
        # v = R^-1 z - H^-1 F x: inputs and states affine in (x, z)
        self._u_x, self._u_z = qp.Psi - qp.Theta @ Hinv_F, qp.Theta @ R_inv
        self._x_x, self._x_z = qp.Phi - qp.Gamma @ Hinv_F, qp.Gamma @ R_inv

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        start = time.perf_counter()
        code = self.library.raw_solve_z(x0)
        elapsed = time.perf_counter() - start
        iterations, value = self.library.last_info
        status = decode(code)
        if status is not Status.OPTIMAL:
            status = status if isinstance(status, Status) else Status.SOLVER_ERROR
            return self.failed(x0, status, f"status {code}", elapsed, iterations,
                               f"hcmpc_solve_z returned {status.value}")
        z = self.library.last_z
        return Solution(
            status=status, value=value, inputs=self._u_x @ x0 + self._u_z @ z,
            states=self._x_x @ x0 + self._x_z @ z, stage_costs=np.zeros(0),
            solve_time=elapsed, iterations=iterations, raw_status=f"status {code}",
            problem=self.problem.name, x0=x0)


class ExportedBackend(Backend):
    name = NAME
    options = OPTIONS
    requires = ("ctypes",)
    status_map = STATUS_MAP

    def supports(self, problem: OptimalControlProblem) -> str:
        if not problem.is_linear_quadratic:
            return ("the exported C controller solves linear-quadratic problems only (linear "
                    "dynamics, quadratic cost, affine sets); use 'ipopt'")
        if find_compiler() is None:
            return "no C compiler found (gcc or cc) to build the exported library"
        return ""

    def build(self, problem: OptimalControlProblem, **options: Any) -> ExportedSolver:
        return ExportedSolver(problem, **self.checked_options(options))
