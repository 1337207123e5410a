"""The ``README.md`` of a nonlinear export: the SQP, its limits, certificates, sets, hashes.

The same sections as the linear export's README (:mod:`hcmpc.export.readme`, whose
tables of sets, certificates and verification it reuses), with the exported
SQP's build line, its warm start and its real-time limits.
"""

from __future__ import annotations

from typing import Any

from hcmpc.export.escape import markdown as md
from hcmpc.export.readme import (Problem, _certificates, _inputs_text, _num, _order, _set_text,
                                 _verification, status_codes)
from hcmpc.export.sqp_source import SOURCES, SQPExportData
from hcmpc.export.verify import Verification

#: how to build the library and link a program with it (also in *Deploying*)
BUILD = ("```sh\nmake            # libhcmpc_controller.a and libhcmpc_controller.so\n"
         "make check      # replays the verification's reference states on this machine\n"
         "cc -std=c99 -O2 -I. main.c libhcmpc_controller.a -lm -o main   # your program\n"
         "```\n\nWith CMake: `add_subdirectory(ctrl)` and link `hcmpc_controller`. Without "
         f"either: `cc -std=c99 -O2 -c {' '.join(SOURCES)} && ar rcs libhcmpc_controller.a "
         f"{' '.join(s.replace('.c', '.o') for s in SOURCES)}`. The link line needs `-lm`.")
#: the smallest call, with the real-time limits
CALL = ("```c\n#include \"hcmpc_controller.h\"\n\ndouble x[HCMPC_NX] = {0}, u[HCMPC_NU];\n"
        "hcmpc_info info;\nhcmpc_set_limits(20, 0.002);   /* at most 20 SQP iterations, 2 ms */\n"
        "if (hcmpc_step(x, u, &info) != HCMPC_OPTIMAL) {\n"
        "    /* not converged: hcmpc_status_name(info.status); u was not written */\n}\n```")


def _limits(data: SQPExportData) -> list[str]:
    budget = f"{data.time_budget!r} s" if data.time_budget > 0 else "none"
    return [f"- iteration cap: {data.max_iter} SQP iterations per step (`HCMPC_MAX_ITER`)",
            f"- time budget: {budget} (`HCMPC_TIME_BUDGET`), checked before each new SQP "
            "iteration with `HCMPC_CLOCK()` (processor time by default; define it as the "
            "target's monotonic clock, in seconds)",
            "- `hcmpc_set_limits(max_iter, time_budget)` changes both at run time; a step that "
            "stops at either returns its status and writes no input",
            "- warm start: each step starts from the previous optimal solution shifted one "
            "stage, as the Python closed loop does; after a status other than optimal, or "
            "`hcmpc_reset()`, the next step starts cold"]


def sqp_readme(data: SQPExportData, *, title: str, hashes: dict[str, str], problem: Problem,
               report: dict[str, Any] | None, verification: Verification | None) -> str:
    """The README text (see the module docstring)."""
    tol, qp = data.opts[0], data.opts[6]
    dt = f"{_num(problem.dt)} s" if problem.dt is not None else "not given (steps only)"
    sets: list[str] = [f"- states, in the order of `x`: {_order('x', problem.states)}",
                       f"- inputs, in the order of `u`: {_order('u', problem.input_names)}",
                       f"- sample time dt: {dt}", "- accepted states: every entry finite", "",
                       "### Input bounds U", "", *_inputs_text(problem.inputs,
                                                               problem.input_names)]
    for label, constraint in problem.sets:
        sets += ["", f"### {md(label)}", "", *_set_text(constraint, problem.states)]
    body = [
        f"# {md(title)}", "",
        ("A self-contained C99 nonlinear HC-MPC controller written by `hcmpc export` (needs "
         "only the C standard library and libm)."), "",
        f"- problem: {md(data.problem)}; nx = {data.nx}, nu = {data.nu}, N = {data.N}",
        ("- solver: hcmpc's converged Gauss-Newton SQP (the Python backend `sqp`), its kernels "
         "written by CasADi's code generator; each iteration's QP by the structured "
         f"active-set method on Riccati recursions (tolerance {qp!r}); converged when the "
         f"KKT residuals are within {tol!r}; no interior-point fallback"),
        *[f"- {md(name)}: {md(value)}" for name, value in hashes.items()], "",
        "## Build and call", "", BUILD, "", CALL, "",
        "## Real-time limits and warm start", "", *_limits(data), "",
        "## Status codes", "", "`hcmpc_step` returns one of (also in `info.status`):", "",
        *status_codes(nonlinear=True), "",
        "## Problem", "", *sets, "",
        "## Certificates", "", *_certificates(report), "",
        "## Verification", "", *_verification(verification), "",
        ("The certificates are about the exact minimiser of the nonlinear program; the SQP "
         "returns a KKT point to the tolerance above (a local solution), which the "
         "verification compares with the Python `sqp` controller step for step (the same "
         "iterations). Re-verify on the target with `make check`."), ""]
    return "\n".join(body)
