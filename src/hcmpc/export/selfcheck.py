"""``hcmpc_check.c``: the verification's reference replayed in C, for the target machine.

The Python controller's states, first inputs and statuses of every verified closed
loop (:attr:`~hcmpc.export.verify.TrajectoryCheck.reference_states` ...) are
written as constant arrays; ``make check`` builds the program against the
library and runs ``hcmpc_step`` at each state: the status must be the
reference's and the input within :data:`~hcmpc.export.verify.INPUT_TOL`
(absolute, scaled by ``max(1, |u|_inf)``). Exit 0 when every state agrees, 1
otherwise, so the comparison runs where the controller runs, without Python.
"""

from __future__ import annotations

import numpy as np

from hcmpc.export.csource import _array
from hcmpc.export.escape import c_comment, c_string
from hcmpc.export.status import c_name
from hcmpc.export.verify import INPUT_TOL, Verification
from hcmpc.solution import Status

#: the self-check's source file
CHECK_FILE = "hcmpc_check.c"


def check_program(result: Verification, nx: int, nu: int, stamp: str,
                  warm_start: bool = False) -> str:
    """The C text of the self-check of ``result`` (module docstring).

    ``warm_start``: the controller carries a warm start (the nonlinear export), which
    ``hcmpc_reset`` clears at the first state of each closed loop.
    """
    states = [c.reference_states for c in result.checks if c.reference_states.size]
    inputs = [c.reference_inputs for c in result.checks if c.reference_states.size]
    statuses = [s for c in result.checks for s in c.reference_statuses]
    X = np.vstack(states) if states else np.zeros((0, nx))
    U = np.nan_to_num(np.vstack(inputs), nan=0.0) if inputs else np.zeros((0, nu))
    codes = ", ".join(c_name(Status(s)) for s in statuses) or "0"  # C has no empty arrays
    count = len(statuses)
    firsts = [int(i == 0) for c in result.checks for i in range(len(c.reference_statuses))]
    first = ("static const int REF_FIRST[] = {" + (", ".join(map(str, firsts)) or "0") + "};\n"
             if warm_start else "")
    reset = "if (REF_FIRST[k]) hcmpc_reset();\n        " if warm_start else ""
    optimal = c_name(Status.OPTIMAL)
    return f"""/* {c_comment(stamp)} */
/* Replays the verification's reference: hcmpc_step at each of the Python controller's
   states must return its status and, when optimal, its input within {INPUT_TOL:g}. */
#include <math.h>
#include <stdio.h>
#include "hcmpc_controller.h"

#define NREF {count}
static const char STAMP[] = {c_string(stamp)};
{_array("REF_X", X)}{_array("REF_U", U)}static const int REF_STATUS[] = {{{codes}}};
{first}
int main(void)
{{
    int bad = 0;
    double worst = 0.0;
    printf("hcmpc_check: %s\\n", STAMP);
    for (int k = 0; k < NREF; ++k) {{
        double u[HCMPC_NU];
        hcmpc_info info;
        {reset}int s = hcmpc_step(REF_X + k * HCMPC_NX, u, &info);
        if (s != REF_STATUS[k]) {{
            printf("state %d: status %s, the Python controller's %s\\n", k,
                   hcmpc_status_name(s), hcmpc_status_name(REF_STATUS[k]));
            ++bad;
            continue;
        }}
        if (s != {optimal}) continue;
        double scale = 1.0, err = 0.0;
        for (int i = 0; i < HCMPC_NU; ++i) scale = fmax(scale, fabs(REF_U[k * HCMPC_NU + i]));
        for (int i = 0; i < HCMPC_NU; ++i)
            err = fmax(err, fabs(u[i] - REF_U[k * HCMPC_NU + i]) / scale);
        worst = fmax(worst, err);
        if (err > {INPUT_TOL!r}) {{
            printf("state %d: input difference %.3e\\n", k, err);
            ++bad;
        }}
    }}
    printf("hcmpc_check: %d states, largest input difference %.2e (tolerance {INPUT_TOL:g}): %s\\n",
           NREF, worst, bad ? "FAILED" : "passed");
    return bad ? 1 : 0;
}}
"""
