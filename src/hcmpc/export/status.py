"""Status codes of the exported controller, declared once for the C sources, ``ctypes`` and docs.

``hcmpc_step`` returns the position of a :class:`~hcmpc.solution.Status` in that
enum (``HCMPC_OPTIMAL = 0``, ...), or one of the negative :data:`REFUSALS`, the
input checks the C code makes before it solves: a state with a non-finite
entry (:data:`INVALID_STATE`, which the Python controller refuses with a
:class:`~hcmpc.exceptions.ConfigError`) and a finite state beyond the export's
declared range ``|x_i| <= HCMPC_X_MAX`` (:data:`OUT_OF_RANGE`, see
:func:`hcmpc.export.data.state_range`), where the C arithmetic could overflow.
The exported solver's own outcomes (``hcmpc_ldp.h``) map onto the statuses
through :data:`LDP_STATUS`, those of the exported SQP of a nonlinear model
(``hc_sqp_solve``, the Python backend ``sqp``'s own codes) through
:data:`SQP_STATUS`, with the iteration cap and the time budget; an "optimal" solve whose input or value is not
finite is returned as ``HCMPC_NUMERICAL_ERROR``, never as optimal.
:func:`table` lists every code for the export's README and *Deploying*.
"""

from __future__ import annotations

from hcmpc.solution import Status
from hcmpc.solvers.sqp import STATUS as SQP_STATUS

#: C code of each status (its position in :class:`Status`)
C_CODES: dict[Status, int] = {status: code for code, status in enumerate(Status)}
#: the C code of a refused (non-finite) state
INVALID_STATE = -1
#: name of the refused-state code (``hcmpc_status_name``)
INVALID_STATE_NAME = "invalid_state"
#: the C code of a finite state outside the declared range ``|x_i| <= HCMPC_X_MAX``
OUT_OF_RANGE = -2
#: name of the out-of-range code (``hcmpc_status_name``)
OUT_OF_RANGE_NAME = "state_out_of_range"
#: the input checks' codes: code -> (C enumerator, name, meaning)
REFUSALS: dict[int, tuple[str, str, str]] = {
    INVALID_STATE: ("HCMPC_INVALID_STATE", INVALID_STATE_NAME, "x has a non-finite entry"),
    OUT_OF_RANGE: ("HCMPC_STATE_OUT_OF_RANGE", OUT_OF_RANGE_NAME,
                   "a finite entry of x exceeds HCMPC_X_MAX in magnitude"),
}
#: what each :class:`Status` means when ``hcmpc_step`` returns it
MEANINGS: dict[Status, str] = {
    Status.OPTIMAL: "solved; u holds the first optimal input",
    Status.INFEASIBLE: "the QP has no solution at x (proven: an unbounded dual ray or a "
                       "violated condition on x alone)",
    Status.MAX_ITERATIONS: "the solver's iteration limit was reached",
    Status.NUMERICAL_ERROR: "the solver failed numerically, or its input or value is not "
                            "finite",
}
#: the outcomes of ``hcmpc_ldp_solve`` (``HCMPC_LDP_*`` in hcmpc_ldp.h) and their statuses
LDP_STATUS: dict[int, Status] = {
    0: Status.OPTIMAL,
    1: Status.INFEASIBLE,
    2: Status.MAX_ITERATIONS,
    3: Status.NUMERICAL_ERROR,
}

#: what each status means for the exported SQP (``SQP_STATUS``: the loop's outcomes)
SQP_MEANINGS: dict[Status, str] = {
    Status.OPTIMAL: "converged (KKT residuals within the tolerance); u holds the first input",
    Status.MAX_ITERATIONS: "the iteration cap (hcmpc_set_limits, --max-iter) was reached "
                           "before convergence",
    Status.TIME_LIMIT: "the time budget (hcmpc_set_limits, --time-budget) ran out before "
                       "convergence; checked before each new SQP iteration",
    Status.NUMERICAL_ERROR: "an SQP iteration's QP could not be solved (an infeasible "
                            "linearisation: x may be infeasible) or a value was not finite",
    Status.SOLVER_ERROR: "the solver's workspace could not be allocated",
}


def c_name(status: Status) -> str:
    """The C enumerator of ``status`` (``HCMPC_OPTIMAL``)."""
    return f"HCMPC_{status.name}"


def table(nonlinear: bool = False) -> list[tuple[str, int, str, str]]:
    """Every code ``hcmpc_step`` can return: ``(enumerator, code, name, meaning)``.

    The refusals first, then the statuses the exported solver produces (the
    others of :class:`Status` are declared in the header but never returned):
    the QP solver's, or with ``nonlinear`` the SQP's (only the non-finite state
    is refused there: the SQP has no declared state range).
    """
    if nonlinear:
        refusals = {INVALID_STATE: REFUSALS[INVALID_STATE]}
        returned, meanings = {*SQP_STATUS.values(), Status.SOLVER_ERROR}, SQP_MEANINGS
    else:
        refusals, returned, meanings = REFUSALS, set(LDP_STATUS.values()), MEANINGS
    rows = [(enum, code, name, meaning) for code, (enum, name, meaning) in refusals.items()]
    rows += [(c_name(s), code, s.value, meanings.get(s, ""))
             for s, code in C_CODES.items() if s in returned]
    return rows


def decode(code: int) -> Status | str:
    """The :class:`Status` of a C code, or the name of a refusal (:data:`REFUSALS`).

    Raises
    ------
    ValueError
        For a code the exported library cannot return.
    """
    if code in REFUSALS:
        return REFUSALS[code][1]
    for status, value in C_CODES.items():
        if value == code:
            return status
    raise ValueError(f"the exported controller returned an unknown status code {code}")
