"""C sources of an exported nonlinear controller: hcmpc's converged SQP with one problem's data.

The algorithm is not generated. The exported folder holds

- ``hcmpc_kernels.c`` (generated): the dynamics, cost and constraint kernels
  written by CasADi's own code generator and their tables, as the Python backend
  ``sqp`` generates them (:func:`hcmpc.transcription.sqp_kernels.kernel_set`);
- ``hcmpc_sqp_solver.c`` (the same in every export): the backend's SQP loop and
  its structured active-set QP (:mod:`hcmpc.transcription._sqp_driver`), byte for
  byte, except that HPIPM's headers are replaced by ``hcmpc_nohpipm.h`` (no
  interior-point fallback: a QP the active set cannot solve ends the step with a
  status) and the loop's stop hook is the time budget;
- ``hcmpc_step.c``, ``hcmpc_sqp.h``, ``hcmpc_nohpipm.h``: fixed files of this
  package (``hcmpc/export/c``): the step, its warm start, the real-time limits;
- ``hcmpc_data.c``, ``hcmpc_controller.h``: the generated data (stage tables,
  bounds, the SQP's options) and the interface;
- ``Makefile`` and ``CMakeLists.txt``.

Nothing but the C standard library and libm is needed. The only text from the
configuration, the stamp naming the problem, passes
:func:`~hcmpc.export.escape.c_comment` (:func:`~hcmpc.export.escape.make_comment`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.export.csource import CFLAGS, LIB_NAME, makefile, status_enum, status_names
from hcmpc.export.escape import c_comment, make_comment
from hcmpc.export.files import write_new
from hcmpc.export.status import SQP_STATUS, c_name

#: the fixed files copied from this package
FIXED_FILES = ("hcmpc_step.c", "hcmpc_sqp.h", "hcmpc_nohpipm.h")
#: the generated files (``hcmpc_sqp_solver.c`` is the same in every export)
GENERATED_FILES = ("hcmpc_controller.h", "hcmpc_data.c", "hcmpc_kernels.c", "hcmpc_sqp_solver.c")
#: the C sources compiled into the library
SOURCES = ("hcmpc_kernels.c", "hcmpc_sqp_solver.c", "hcmpc_data.c", "hcmpc_step.c")
#: the headers every object depends on
HEADERS = ("hcmpc_controller.h", "hcmpc_sqp.h", "hcmpc_nohpipm.h")
#: HPIPM's headers in the backend's source, replaced by ``hcmpc_nohpipm.h``
HPIPM_INCLUDES = "".join(f'#include "hpipm_d_ocp_qp{part}.h"\n'
                         for part in ("_dim", "", "_sol", "_ipm"))
#: the kernel tables of the backend's source, given external linkage for the solver's file
TABLES = {"static const int HC_ROWS[]": "const int HC_ROWS[]",
          "static hc_kernel_t HC_KERNELS[]": "hc_kernel_t HC_KERNELS[]"}


@dataclass(frozen=True)
class SQPExportData:
    """One problem's data for the exported SQP (read from the Python ``sqp`` solver).

    Attributes
    ----------
    problem : str
    N, nx, nu : int
    stage_nk, stage_kid, row_offset : tuple of int
        Constraint kernels per stage, their ids, the first path row of each stage.
    lbx, ubx, lbu, ubu : ndarray
        Bounds per stage (``(N+1, nx)``, ``(N, nu)``; infinite where absent).
    sizes : tuple of int
        The kernels' largest work sizes (``sz_arg, sz_res, sz_iw, sz_w``).
    opts : tuple of float
        ``hc_sqp_solve``'s options (tolerances, limits) of the Python solver.
    time_budget : float
        Seconds per step (0: none).
    source : str
        The backend's C (kernels and SQP), as the Python backend compiles it.
    solver : str
        Its problem-independent part (the SQP), the end of ``source``.
    """

    problem: str
    N: int
    nx: int
    nu: int
    stage_nk: tuple[int, ...]
    stage_kid: tuple[int, ...]
    row_offset: tuple[int, ...]
    lbx: np.ndarray
    ubx: np.ndarray
    lbu: np.ndarray
    ubu: np.ndarray
    sizes: tuple[int, int, int, int]
    opts: tuple[float, ...]
    time_budget: float
    source: str
    solver: str

    @property
    def ng(self) -> int:
        """Path rows over the horizon."""
        return self.row_offset[-1]

    @property
    def max_iter(self) -> int:
        """The iteration cap."""
        return int(self.opts[1])

    def digest(self) -> str:
        """SHA-256 over the source, the tables and the options (identifies the controller)."""
        h = hashlib.sha256(self.source.encode())
        for part in (self.stage_nk, self.stage_kid, self.row_offset, self.sizes, self.opts,
                     (self.time_budget,)):
            h.update(repr(tuple(part)).encode())
        for arr in (self.lbx, self.ubx, self.lbu, self.ubu):
            h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        return h.hexdigest()


def sqp_data(solver: Any, time_budget: float = 0.0) -> SQPExportData:
    """The export data of a built Python ``sqp`` solver (:class:`~hcmpc.solvers.sqp.SQPSolver`).

    Raises
    ------
    ConfigError
        (field ``model``) when the backend's source does not have the expected HPIPM
        includes (it changed shape: the export would not be the same algorithm).
    """
    from hcmpc.transcription import sqp_kernels as sk
    from hcmpc.transcription._sqp_driver import source as driver_source

    layout, kset, problem = solver.layout, solver.kernels, solver.problem
    algorithm = driver_source()
    if HPIPM_INCLUDES not in algorithm or not kset.source.endswith(algorithm) \
            or not all(t in kset.source for t in TABLES):
        raise HCMPCError("the sqp backend's C source is no longer laid out as the export "
                         "expects (kernels, tables, then the SQP with HPIPM's headers); the "
                         "nonlinear export needs updating")
    ids = sk.stage_kernels(layout, kset)
    return SQPExportData(
        problem=problem.name, N=problem.N, nx=problem.nx, nu=problem.nu,
        stage_nk=tuple(len(s) for s in ids), stage_kid=tuple(i for s in ids for i in s),
        row_offset=tuple(int(v) for v in solver._offsets), lbx=np.array(layout.lbx, float),
        ubx=np.array(layout.ubx, float), lbu=np.array(layout.lbu, float),
        ubu=np.array(layout.ubu, float), sizes=tuple(int(v) for v in kset.sizes),
        opts=tuple(float(v) for v in solver._opts), time_budget=float(time_budget),
        source=kset.source, solver=algorithm)


def _number(v: float) -> str:
    if np.isposinf(v):
        return "INFINITY"
    if np.isneginf(v):
        return "-INFINITY"
    return f"{v:.17g}"


def _table(ctype: str, name: str, values: Any, size: str) -> str:
    flat = np.asarray(values, dtype=float).reshape(-1)
    text = [_number(v) if ctype == "double" else str(int(v)) for v in flat] or ["0"]
    body = ",\n".join("    " + ", ".join(text[i:i + 4]) for i in range(0, len(text), 4))
    return f"const {ctype} {name}[{size}] = {{\n{body}\n}};\n"


def header(data: SQPExportData, stamp: str) -> str:
    """``hcmpc_controller.h``: dimensions, limits, status codes and the functions."""
    return f"""/* {c_comment(stamp)} */
#ifndef HCMPC_CONTROLLER_H
#define HCMPC_CONTROLLER_H

#define HCMPC_NX {data.nx}  /* states */
#define HCMPC_NU {data.nu}  /* inputs */
#define HCMPC_N {data.N}  /* prediction horizon */
/* the defaults of the real-time limits (hcmpc_set_limits changes them) */
#define HCMPC_MAX_ITER {data.max_iter}  /* SQP iterations per step */
#define HCMPC_TIME_BUDGET {data.time_budget!r}  /* seconds per step; 0: none */
/* sizes of the solver's tables (hcmpc_data.c) */
#define HCMPC_NG {data.ng}
#define HCMPC_NKID {max(len(data.stage_kid), 1)}
#define HCMPC_SZ_ARG {data.sizes[0]}
#define HCMPC_SZ_RES {data.sizes[1]}
#define HCMPC_SZ_IW {data.sizes[2]}
#define HCMPC_SZ_W {data.sizes[3]}
#define HCMPC_SQP_CODES {max(SQP_STATUS) + 1}

{status_enum()}

typedef struct {{
    int status;      /* an hcmpc_status */
    int iterations;  /* SQP iterations of this step */
    double value;    /* V(x), the optimal value; NAN when status != HCMPC_OPTIMAL */
}} hcmpc_info;

/* The HC-MPC feedback u = mu(x) (eq:closed-loop-control) by hcmpc's converged SQP, warm-
   started from the previous step's solution shifted one stage (hcmpc_reset: the next step
   starts cold). Writes the first input to u (HCMPC_NU entries) only when the status is
   HCMPC_OPTIMAL, and then every entry of u and info->value is finite. Returns the status
   (also in info->status; info may be NULL). A state with a non-finite entry returns
   HCMPC_INVALID_STATE. Not reentrant: the warm start and the workspace are static (the
   workspace is allocated by the first call). */
int hcmpc_step(const double *x, double *u, hcmpc_info *info);

/* Forget the warm start: the next hcmpc_step starts cold (after a jump of the state). */
void hcmpc_reset(void);

/* The real-time limits: at most max_iter SQP iterations per step (HCMPC_MAX_ITERATIONS
   beyond), and a step stops before a new iteration once time_budget seconds have passed
   (HCMPC_TIME_LIMIT; 0: no budget; the clock is HCMPC_CLOCK, processor time unless the
   build defines it). Returns 0, or -1 (nothing changed) for a negative or non-finite value. */
int hcmpc_set_limits(int max_iter, double time_budget);

/* The last optimal prediction: states (HCMPC_N + 1) x HCMPC_NX and inputs HCMPC_N x HCMPC_NU,
   row after row (either may be NULL); -1 when the last step was not optimal. */
int hcmpc_prediction(double *states, double *inputs);

/* The status's name as the Python controller reports it ("optimal", "max_iterations", ...). */
const char *hcmpc_status_name(int status);

#endif
"""


def data_source(data: SQPExportData, stamp: str) -> str:
    """``hcmpc_data.c``: the problem's tables, the status map and ``hcmpc_status_name``."""
    codes = ", ".join(c_name(SQP_STATUS[k]) if k in SQP_STATUS else "HCMPC_SOLVER_ERROR"
                      for k in range(max(SQP_STATUS) + 1))
    n1, N = "HCMPC_N + 1", "HCMPC_N"
    return (f"/* {c_comment(stamp)} */\n#include <math.h>\n#include \"hcmpc_sqp.h\"\n\n"
            + _table("int", "hcmpc_stage_nk", data.stage_nk, n1)
            + _table("int", "hcmpc_stage_kid", data.stage_kid, "HCMPC_NKID")
            + _table("int", "hcmpc_row_offset", data.row_offset, "HCMPC_N + 2")
            + _table("double", "hcmpc_lbx", data.lbx, f"({n1}) * HCMPC_NX")
            + _table("double", "hcmpc_ubx", data.ubx, f"({n1}) * HCMPC_NX")
            + _table("double", "hcmpc_lbu", data.lbu, f"{N} * HCMPC_NU")
            + _table("double", "hcmpc_ubu", data.ubu, f"{N} * HCMPC_NU")
            + _table("casadi_int", "hcmpc_sizes", data.sizes, "4")
            + _table("double", "hcmpc_opts", data.opts, "8")
            + f"const int hcmpc_sqp_status[HCMPC_SQP_CODES] = {{{codes}}};\n\n"
            + "const char *hcmpc_status_name(int status)\n{\n    switch (status) {\n"
            + status_names() + "\n    default: return \"unknown\";\n    }\n}\n")


def kernels_source(data: SQPExportData, stamp: str) -> str:
    """``hcmpc_kernels.c``: the CasADi-generated kernels and their tables (external linkage)."""
    text = data.source[: len(data.source) - len(data.solver)]
    for old, new in TABLES.items():
        text = text.replace(old, new, 1)
    return (f"/* {c_comment(stamp)} */\n/* The problem's kernels, written by CasADi's code "
            "generator as the Python backend 'sqp' generates them. */\n"
            "#if defined(__GNUC__)\n#pragma GCC diagnostic ignored \"-Wunused-parameter\"  "
            "/* CasADi's kernel signature */\n#endif\n" + text)


def solver_source(data: SQPExportData) -> str:
    """``hcmpc_sqp_solver.c``: the backend's SQP with ``hcmpc_nohpipm.h`` and the time budget.

    The same text in every export (no stamp: nothing in it depends on the problem).
    """
    head = ("/* hcmpc's compiled SQP, as the Python backend 'sqp' compiles it, without HPIPM "
            "(part of hcmpc, MIT licence). */\n#include \"hcmpc_sqp.h\"\n"
            "#define HC_SQP_STOP(s) ((void)(s), hcmpc_over_budget())\n")
    return head + data.solver.replace(HPIPM_INCLUDES, '#include "hcmpc_nohpipm.h"\n', 1)


def cmakelists(stamp: str) -> str:
    """``CMakeLists.txt`` building the static library ``hcmpc_controller`` (C99, libm)."""
    return f"""# {make_comment(stamp)}
cmake_minimum_required(VERSION 3.10)
project(hcmpc_controller C)
set(CMAKE_C_STANDARD 99)
add_library({LIB_NAME} STATIC {" ".join(SOURCES)})
target_include_directories({LIB_NAME} PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})
target_compile_options({LIB_NAME} PRIVATE -O2)
target_link_libraries({LIB_NAME} PUBLIC m)
"""


def write_sqp_sources(folder: Path, data: SQPExportData, stamp: str) -> list[Path]:
    """Write the generated and fixed sources, ``Makefile`` and ``CMakeLists.txt`` as new files."""
    texts = {"hcmpc_controller.h": header(data, stamp), "hcmpc_data.c": data_source(data, stamp),
             "hcmpc_kernels.c": kernels_source(data, stamp),
             "hcmpc_sqp_solver.c": solver_source(data),
             "Makefile": makefile(stamp, SOURCES, HEADERS), "CMakeLists.txt": cmakelists(stamp)}
    fixed = resources.files("hcmpc.export").joinpath("c")
    for name in FIXED_FILES:
        texts[name] = fixed.joinpath(name).read_text(encoding="utf-8")
    return [write_new(folder / name, text) for name, text in texts.items()]


def traced_solver(controller: Any) -> Any:
    """The Python ``sqp`` solver of ``controller``'s problem, or a :class:`ConfigError` why not."""
    solver = controller.solver
    if getattr(solver, "backend_name", "") != "sqp":
        raise ConfigError("solver.backend", "the nonlinear export mirrors the 'sqp' backend; "
                          f"got {getattr(solver, 'backend_name', type(solver).__name__)!r}")
    if not getattr(solver, "compiled", False):
        raise ConfigError("model", "the sqp backend could not compile its kernels here (no C "
                          "compiler, or CasADi without HPIPM), so there is no Python controller "
                          "to verify the export against")
    return solver
