"""C99 sources of an exported controller: header, data and step function, Makefile.

The generated ``hcmpc_controller.c`` holds the arrays of
:class:`~hcmpc.export.data.ExportData` as ``static const double`` (printed with 17
significant digits, which reproduce every double exactly) and
``hcmpc_step``; the solver is ``hcmpc_ldp.c``, copied from this package
(``hcmpc/export/c``). Nothing else is needed: ``<math.h>`` (``sqrt``,
``isfinite``, ``NAN``) is the only library. The only text from the
configuration, the stamp naming the problem, passes :func:`~hcmpc.export.escape.c_comment`
(:func:`~hcmpc.export.escape.make_comment` in the ``Makefile``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from hcmpc.export.data import ExportData, state_range
from hcmpc.export.escape import c_comment, c_string, make_comment
from hcmpc.export.files import write_new
from hcmpc.export.status import (C_CODES, INVALID_STATE, LDP_STATUS, OUT_OF_RANGE, REFUSALS,
                                 c_name)

#: the solver's sources in this package, copied into every export
SOLVER_FILES = ("hcmpc_ldp.c", "hcmpc_ldp.h")
#: the generated sources
CONTROLLER_FILES = ("hcmpc_controller.c", "hcmpc_controller.h")
#: the C compiler's flags, for the verification build and the Makefile alike
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra")
#: the library the Makefile builds (static) and the verification loads (shared)
LIB_NAME = "hcmpc_controller"


def _array(name: str, values: np.ndarray) -> str:
    flat = np.asarray(values, dtype=float).reshape(-1)
    if flat.size == 0:  # C has no empty arrays; the code never reads this entry
        return f"static const double {name}[1] = {{0.0}};\n"
    body = ",\n".join("    " + ", ".join(f"{v:.17g}" for v in flat[i : i + 4])
                      for i in range(0, flat.size, 4))
    return f"static const double {name}[{flat.size}] = {{\n{body}\n}};\n"


def status_enum() -> str:
    """The C ``hcmpc_status`` enum: every refusal and every :class:`~hcmpc.solution.Status`."""
    codes = [f"    {enum} = {code},  /* {c_comment(meaning)} */"
             for code, (enum, _, meaning) in REFUSALS.items()]
    codes += [f"    {c_name(s)} = {code},  /* {c_comment(s.value)} */" for s, code in C_CODES.items()]
    return "typedef enum {\n" + "\n".join(codes) + "\n} hcmpc_status;"


def header(data: ExportData, stamp: str) -> str:
    """``hcmpc_controller.h``: dimensions, status codes, ``hcmpc_info`` and ``hcmpc_step``."""
    return f"""/* {c_comment(stamp)} */
#ifndef HCMPC_CONTROLLER_H
#define HCMPC_CONTROLLER_H

#define HCMPC_NX {data.nx}  /* states */
#define HCMPC_NU {data.nu}  /* inputs */
#define HCMPC_NZ {data.nz}  /* variables of the QP (hcmpc_solve_z) */
/* the declared state range: a state with |x[i]| > HCMPC_X_MAX is refused with
   HCMPC_STATE_OUT_OF_RANGE (beyond it the arithmetic could overflow) */
#define HCMPC_X_MAX {state_range(data)!r}

{status_enum()}

typedef struct {{
    int status;      /* an hcmpc_status */
    int iterations;  /* working-set changes of the solver */
    double value;    /* V(x), the optimal value; NAN when status != HCMPC_OPTIMAL */
}} hcmpc_info;

/* The HC-MPC feedback u = mu(x) (eq:closed-loop-control): solves the QP at x (HCMPC_NX
   entries) and writes the first optimal input to u (HCMPC_NU entries). Returns the status
   (also in info->status; info may be NULL). u is written only when the status is
   HCMPC_OPTIMAL, and then every entry of u and info->value is finite. A state with a
   non-finite entry returns HCMPC_INVALID_STATE, one beyond HCMPC_X_MAX
   HCMPC_STATE_OUT_OF_RANGE. Not reentrant: the solver's workspace is static. */
int hcmpc_step(const double *x, double *u, hcmpc_info *info);

/* The QP's solution z (HCMPC_NZ entries) at x, in the least-distance form the export uses
   (z = R v + R^-T F x, see hcmpc.export.data); for tools that need the whole prediction. */
int hcmpc_solve_z(const double *x, double *z_out, hcmpc_info *info);

/* The status's name as the Python controller reports it ("optimal", "infeasible", ...). */
const char *hcmpc_status_name(int status);

#endif
"""


def _workspace(data: ExportData) -> str:
    nz, m = max(data.nz, 1), max(data.m, 1)
    return f"""static int work_set[{nz}];
static char in_set[{m}];
static double lam[{nz}], lam_star[{nz}], tmp[{nz}], tmp2[{nz}], z[{nz}];
static double chol[{nz * nz}], gram[{nz * nz}], d[{m}];
static hcmpc_ldp_work work = {{work_set, in_set, lam, lam_star, chol, gram, tmp, tmp2}};
static const hcmpc_ldp ldp = {{{data.nz}, {data.m}, M, {data.settings.max_iter}, \
{data.settings.primal_tol!r}, {data.settings.dual_tol!r}, {data.settings.dep_tol!r}}};
"""


def status_names() -> str:
    """The ``case`` lines of ``hcmpc_status_name``."""
    cases = [f"    case {enum}: return {c_string(name)};" for enum, name, _ in REFUSALS.values()]
    cases += [f"    case {c_name(s)}: return {c_string(s.value)};" for s in C_CODES]
    return "\n".join(cases)


def controller(data: ExportData, stamp: str) -> str:
    """``hcmpc_controller.c``: the constant arrays, ``hcmpc_step`` and ``hcmpc_solve_z``."""
    arrays = "".join(_array(name, values) for name, values in data.arrays().items())
    ldp_codes = ", ".join(c_name(LDP_STATUS[k]) for k in sorted(LDP_STATUS))
    return f"""/* {c_comment(stamp)} */
#include <math.h>
#include "hcmpc_controller.h"
#include "hcmpc_ldp.h"

{arrays}
{_workspace(data)}
static const int ldp_status[] = {{{ldp_codes}}};

const char *hcmpc_status_name(int status)
{{
    switch (status) {{
{status_names()}
    default: return "unknown";
    }}
}}
{_functions(data)}"""


def _functions(data: ExportData) -> str:
    """The C functions: the right-hand side ``d0 + Dx x``, the solve and the affine outputs."""
    nx, nu, nz, m, k = data.nx, data.nu, data.nz, data.m, data.fixed_d0.size
    tol = data.settings.primal_tol
    return f"""
static int finish(int status, int iterations, double value, hcmpc_info *info)
{{
    if (info) {{
        info->status = status;
        info->iterations = iterations;
        info->value = value;
    }}
    return status;
}}

static int solve(const double *x, hcmpc_info *info)
{{
    for (int i = 0; i < {nx}; ++i)
        if (!isfinite(x[i])) return finish({REFUSALS[INVALID_STATE][0]}, 0, NAN, info);
    for (int i = 0; i < {nx}; ++i)
        if (fabs(x[i]) > HCMPC_X_MAX) return finish({REFUSALS[OUT_OF_RANGE][0]}, 0, NAN, info);
    for (int i = 0; i < {k}; ++i) {{  /* rows that do not depend on the inputs */
        double r = FIXED_D0[i];
        for (int j = 0; j < {nx}; ++j) r += FIXED_DX[i * {nx} + j] * x[j];
        if (r < -{tol!r} * (1.0 + fabs(FIXED_D0[i]))) return finish(HCMPC_INFEASIBLE, 0, NAN, info);
    }}
    for (int i = 0; i < {m}; ++i) {{
        double r = D0[i];
        for (int j = 0; j < {nx}; ++j) r += DX[i * {nx} + j] * x[j];
        d[i] = r;
    }}
    int iterations = 0;
    int outcome = hcmpc_ldp_solve(&ldp, d, z, &work, &iterations);
    int status = ldp_status[outcome];
    if (status != HCMPC_OPTIMAL) return finish(status, iterations, NAN, info);
    double value = 0.0;
    for (int i = 0; i < {nz}; ++i) value += 0.5 * z[i] * z[i];
    for (int i = 0; i < {nx}; ++i)
        for (int j = 0; j < {nx}; ++j) value += x[i] * VX[i * {nx} + j] * x[j];
    if (!isfinite(value)) return finish(HCMPC_NUMERICAL_ERROR, iterations, NAN, info);
    return finish(status, iterations, value, info);
}}

int hcmpc_solve_z(const double *x, double *z_out, hcmpc_info *info)
{{
    int status = solve(x, info);
    if (status != HCMPC_OPTIMAL) return status;
    for (int i = 0; i < {nz}; ++i)
        if (!isfinite(z[i])) return finish(HCMPC_NUMERICAL_ERROR, info ? info->iterations : 0,
                                           NAN, info);
    for (int i = 0; i < {nz}; ++i) z_out[i] = z[i];
    return status;
}}

int hcmpc_step(const double *x, double *u, hcmpc_info *info)
{{
    double out[{max(nu, 1)}];
    int status = solve(x, info);
    if (status != HCMPC_OPTIMAL) return status;
    for (int r = 0; r < {nu}; ++r) {{
        double s = 0.0;
        for (int j = 0; j < {nx}; ++j) s += KX[r * {nx} + j] * x[j];
        for (int j = 0; j < {nz}; ++j) s += KZ[r * {nz} + j] * z[j];
        if (!isfinite(s)) return finish(HCMPC_NUMERICAL_ERROR, info ? info->iterations : 0,
                                        NAN, info);
        out[r] = s;
    }}
    for (int r = 0; r < {nu}; ++r) u[r] = out[r];  /* written only when every entry is finite */
    return status;
}}
"""


def makefile(stamp: str = "", sources: tuple[str, ...] | None = None,
             headers: tuple[str, ...] = ("hcmpc_controller.h", "hcmpc_ldp.h")) -> str:
    """A ``Makefile`` building ``lib<LIB_NAME>.a`` and ``.so`` with :data:`CFLAGS`.

    ``sources`` (default: the linear export's) are compiled, each depending on ``headers``.
    """
    if sources is None:
        sources = tuple(f for f in (*CONTROLLER_FILES, *SOLVER_FILES) if f.endswith(".c"))
    objs = " ".join(f.replace(".c", ".o") for f in sources)
    return f"""# Builds the exported HC-MPC controller (C99, needs only libm).
# {make_comment(stamp)}
CC ?= cc
CFLAGS ?= {" ".join(CFLAGS)}
OBJS = {objs}

all: lib{LIB_NAME}.a lib{LIB_NAME}.so

%.o: %.c {" ".join(headers)}
\t$(CC) $(CFLAGS) -c $< -o $@

lib{LIB_NAME}.a: $(OBJS)
\t$(AR) rcs $@ $^

lib{LIB_NAME}.so: $(OBJS)
\t$(CC) -shared -o $@ $^ -lm

# the verification's reference replayed on this machine (written when the export was verified)
check: hcmpc_check
\t./hcmpc_check

hcmpc_check: hcmpc_check.c lib{LIB_NAME}.a
\t$(CC) $(CFLAGS) -o $@ hcmpc_check.c lib{LIB_NAME}.a -lm

clean:
\trm -f $(OBJS) lib{LIB_NAME}.a lib{LIB_NAME}.so hcmpc_check

.PHONY: all check clean
"""


def write_sources(folder: Path, data: ExportData, stamp: str) -> list[Path]:
    """Write the generated sources, the solver's and the Makefile as new files in ``folder``.

    ``folder`` is a fresh folder (:func:`hcmpc.export.files.staging`): every file
    is created there, never opened through an existing name or link.
    """
    texts = {"hcmpc_controller.h": header(data, stamp),
             "hcmpc_controller.c": controller(data, stamp), "Makefile": makefile(stamp)}
    source = resources.files("hcmpc.export").joinpath("c")
    for name in SOLVER_FILES:
        texts[name] = source.joinpath(name).read_text(encoding="utf-8")
    return [write_new(folder / name, text) for name, text in texts.items()]
