"""``export-c``: an opt-in backend that solves each QP with the exported C library.

The problem's condensed QP is exported (:mod:`hcmpc.export.data`), compiled once into
hcmpc's cache (keyed by the data's SHA-256, verified like the solver kernels before
every load: :func:`hcmpc.compilation.verified_library`) and called through ``ctypes``
(``hcmpc_solve_z``); the predicted inputs and states come from the prediction maps
of the condensed QP, as for ``daqp``, and :meth:`BuiltSolver.solve` checks them.
The solver starts cold at every call (warm starts are not read).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

from hcmpc.compilation import CompiledLibrary, find_compiler, verified_library
from hcmpc.export.build import CompiledController, compile_library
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
#: the cache folder of its libraries (``<cache>/export``)
CACHE_KIND = "export"
#: its options (the condensing choice of ``daqp``)
OPTIONS = {"prestabilise": DAQP_OPTIONS["prestabilise"]}
#: the exported library's status codes
STATUS_MAP = {code: status for status, code in C_CODES.items()}


def cached_library(data: Any) -> CompiledLibrary:
    """The compiled library of ``data`` in hcmpc's cache, verified (built on a miss).

    Through :func:`hcmpc.compilation.verified_library`, the kernel cache's checks:
    a library that is truncated, replaced, a link, not ours or writable by
    others is rebuilt, never loaded.
    """
    from hcmpc.export.api import data_hash

    key = data_hash(data)[:32]

    def build(folder: Path) -> Path:
        write_sources(folder, data, f"hcmpc {NAME} backend, data sha256 {key}")
        return compile_library(folder)

    return verified_library(CACHE_KIND, "hcmpc_export", key, build,
                            {"data_sha256": data_hash(data)})


class ExportedSolver(BuiltSolver):
    """The condensed QP solved by its exported C library (see the module docstring)."""

    backend_name = NAME
    tolerances = DaqpSolver.tolerances

    def __init__(self, problem: OptimalControlProblem, prestabilise: bool | None = None) -> None:
        self.problem = problem
        self.qp = qp = condense(problem, prestabilise)
        self.data = qp_data(qp, problem.name)
        #: the cached library (path, compile time, cache hit), as the kernel backends have
        self.library = cached_library(self.data)
        self.library.verify()  # once more right before loading: still the file just checked
        self.controller = CompiledController(self.library.path, problem.nx, problem.nu, qp.n_var)
        upper = sla.cholesky(qp.H, lower=False)
        R_inv = sla.solve_triangular(upper, np.eye(qp.n_var), lower=False)
        Hinv_F = R_inv @ (R_inv.T @ qp.F)
        # v = R^-1 z - H^-1 F x: inputs and states affine in (x, z)
        self._u_x, self._u_z = qp.Psi - qp.Theta @ Hinv_F, qp.Theta @ R_inv
        self._x_x, self._x_z = qp.Phi - qp.Gamma @ Hinv_F, qp.Gamma @ R_inv

    def _solve(self, x0: np.ndarray, warm_start: Solution | None) -> Solution:
        start = time.perf_counter()
        code = self.controller.raw_solve_z(x0)
        elapsed = time.perf_counter() - start
        iterations, value = self.controller.last_info
        status = decode(code)
        if status is not Status.OPTIMAL:
            status = status if isinstance(status, Status) else Status.SOLVER_ERROR
            return self.failed(x0, status, f"status {code}", elapsed, iterations,
                               f"hcmpc_solve_z returned {status.value}")
        z = self.controller.last_z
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
