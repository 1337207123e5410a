"""Status codes of the exported controller, declared once for the C sources and ``ctypes``.

``hcmpc_step`` returns the position of a :class:`~hcmpc.solution.Status` in that
enum (``HCMPC_OPTIMAL = 0``, ...), or :data:`INVALID_STATE` for a state with a
non-finite entry (which the Python controller refuses with a
:class:`~hcmpc.exceptions.ConfigError`). The exported solver's own outcomes
(``hcmpc_ldp.h``) map onto them through :data:`LDP_STATUS`.
"""

from __future__ import annotations

from hcmpc.solution import Status

#: C code of each status (its position in :class:`Status`)
C_CODES: dict[Status, int] = {status: code for code, status in enumerate(Status)}
#: the C code of a refused (non-finite) state
INVALID_STATE = -1
#: name of the refused-state code (``hcmpc_status_name``)
INVALID_STATE_NAME = "invalid_state"
#: the outcomes of ``hcmpc_ldp_solve`` (``HCMPC_LDP_*`` in hcmpc_ldp.h) and their statuses
LDP_STATUS: dict[int, Status] = {
    0: Status.OPTIMAL,
    1: Status.INFEASIBLE,
    2: Status.MAX_ITERATIONS,
    3: Status.NUMERICAL_ERROR,
}


def c_name(status: Status) -> str:
    """The C enumerator of ``status`` (``HCMPC_OPTIMAL``)."""
    return f"HCMPC_{status.name}"


def decode(code: int) -> Status | str:
    """The :class:`Status` of a C code, or :data:`INVALID_STATE_NAME`.

    Raises
    ------
    ValueError
        For a code the exported library cannot return.
    """
    if code == INVALID_STATE:
        return INVALID_STATE_NAME
    for status, value in C_CODES.items():
        if value == code:
            return status
    raise ValueError(f"the exported controller returned an unknown status code {code}")
