"""Exception hierarchy of hcmpc.

Every error the library raises on purpose derives from :class:`HCMPCError`.
Configuration errors also derive from :class:`ValueError` so that generic
``except ValueError`` handlers keep working.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def one_line(err: BaseException) -> str:
    """An exception's message on one line (its type name when the message is empty)."""
    return " ".join(str(err).split()) or type(err).__name__


class HCMPCError(Exception):
    """Base class of every exception raised by hcmpc."""


class ConfigError(HCMPCError, ValueError):
    """A problem description or configuration is invalid.

    Parameters
    ----------
    field : str
        Dotted name of the offending field (``"cost.Q"``, ``"horizon.Ntilde"``).
    message : str
        What was expected, what was received, and how to fix it.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")

    def renamed(self, field: str) -> ConfigError:
        """The same error reported under another field name (a TOML key, a CLI flag)."""
        return ConfigError(field, self.message)


class ExecutionError(HCMPCError, RuntimeError):
    """Independent work could not run where it was asked to (a process pool that cannot start).

    Raised once for the whole run, never per work unit; the message names the
    cause and the fix.
    """


class BackendUnavailableError(HCMPCError, ImportError):
    """A solver backend is unknown or its package is not installed."""


class SolverError(HCMPCError, RuntimeError):
    """A backend failed for a reason other than infeasibility."""


class InfeasibleError(HCMPCError, RuntimeError):
    """An optimal-control problem has no feasible point at the given state.

    Attributes
    ----------
    problem : str
        Which problem failed (``"HC(N=5, Ntilde=3)"``, ``"UC(M=2)"``).
    state : numpy.ndarray
        The initial state at which it failed.
    detail : str
        Stage or constraint information where the backend reports it.
    """

    def __init__(self, problem: str, state: Any, detail: str = "") -> None:
        self.problem = problem
        self.state = np.asarray(state, dtype=float)
        self.detail = detail
        state_txt = np.array2string(self.state, precision=6, separator=", ")
        msg = f"{problem} is infeasible at x = {state_txt}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


def check_finite(field: str, array: Any) -> np.ndarray:
    """Convert ``array`` to float and reject NaN/inf entries, naming ``field``."""
    try:
        values = np.asarray(array, dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigError(field, f"expected numbers, got {array!r}") from err
    if not np.all(np.isfinite(values)):
        raise ConfigError(field, f"entries must be finite, got {values.tolist()}")
    return values
