"""Size limits checked before hcmpc allocates: horizons, closed-loop steps, memory.

One place for every bound on the work a problem or a run may ask for. A
request above a limit is refused at once with a one-line
:class:`~hcmpc.exceptions.ConfigError` that names the limit and how to raise
it, instead of a ``MemoryError`` (or a full machine) minutes later.

============================  ==============================  ======================
limit                         default                         raise it with
============================  ==============================  ======================
prediction horizon ``N``      5000 (sum of schedule lengths)  ``HCMPC_MAX_HORIZON``
closed-loop steps             10 000 000                      ``HCMPC_MAX_STEPS``
estimated memory of one       half of the memory available    ``HCMPC_MAX_MEMORY_MB``
problem or trajectory         when the check runs
============================  ==============================  ======================

From Python, :func:`using` raises them for a block::

    with hcmpc.limits.using(max_steps=10**8):
        simulate(mpc, x0, 10**8)

The memory estimates are deliberately rough upper bounds, and include the
JSON a command writes of a closed loop (:func:`output_mb`): a
linear-quadratic problem is condensed into dense matrices of size about
``(N nu) x (N (nx + nu))`` (DAQP, OSQP); other problems keep sparse
stage-wise data that grows linearly in ``N``.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, fields, replace
from typing import Any

from hcmpc.exceptions import ConfigError

#: environment variable of each limit
ENV = {"max_horizon": "HCMPC_MAX_HORIZON", "max_steps": "HCMPC_MAX_STEPS",
       "max_memory_mb": "HCMPC_MAX_MEMORY_MB"}
_FLOAT = 8  # bytes per float64
#: bytes per number of a JSON result while it is built and written (measured: about 160)
_JSON_BYTES = 200
#: estimates below this many MB are not compared with the available memory (saves a read)
_SMALL_MB = 256.0


@dataclass(frozen=True)
class Limits:
    """The limits in force.

    Attributes
    ----------
    max_horizon : int
        Largest prediction horizon ``N`` (a schedule's total length).
    max_steps : int
        Most closed-loop steps of one run.
    max_memory_mb : float or None
        Largest estimated memory of one problem or trajectory in MB; ``None``
        means half of the memory available when the check runs, ``inf`` no
        memory limit at all (``HCMPC_MAX_MEMORY_MB=inf``).
    """

    max_horizon: int = 5000
    max_steps: int = 10_000_000
    max_memory_mb: float | None = None


_OVERRIDE: contextvars.ContextVar[Limits | None] = contextvars.ContextVar(
    "hcmpc_limits", default=None)


def _env_number(name: str, integer: bool) -> float | None:
    """The positive number of variable ``name`` (``inf``: no limit, for the memory only)."""
    text = os.environ.get(name)
    if text is None or not text.strip():
        return None
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        value = -1
    if not value > 0:  # (NaN too)
        extra = "" if integer else " (or inf: no memory limit)"
        raise ConfigError(name, f"expected a positive {'integer' if integer else 'number'}"
                                f"{extra}, got {text!r}")
    return value


def current() -> Limits:
    """The limits in force: :func:`using` overrides, else the environment, else the defaults."""
    override = _OVERRIDE.get()
    if override is not None:
        return override
    base = Limits()
    changes: dict[str, Any] = {}
    for f in fields(Limits):
        value = _env_number(ENV[f.name], integer=f.name != "max_memory_mb")
        if value is not None:
            changes[f.name] = value
    return replace(base, **changes)


@contextlib.contextmanager
def using(**changes: float | None) -> Iterator[Limits]:
    """Use other limits within the block (``max_horizon=``, ``max_steps=``, ``max_memory_mb=``)."""
    unknown = sorted(set(changes) - set(ENV))
    if unknown:
        raise ConfigError("limits", f"unknown limits {unknown}; known: {sorted(ENV)}")
    token = _OVERRIDE.set(replace(current(), **changes))  # type: ignore[arg-type]
    try:
        yield _OVERRIDE.get()  # type: ignore[misc]
    finally:
        _OVERRIDE.reset(token)


def available_memory_mb() -> float | None:
    """Memory available to new allocations now (``MemAvailable``), in MB; None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (ValueError, OSError, AttributeError):
        return None


def memory_budget_mb(limits: Limits | None = None) -> tuple[float | None, str]:
    """The memory limit in MB (None: unknown) and how it was set, for messages."""
    limits = limits or current()
    if limits.max_memory_mb is not None and math.isinf(limits.max_memory_mb):
        return None, f"{ENV['max_memory_mb']}=inf: no limit"
    if limits.max_memory_mb is not None:
        return float(limits.max_memory_mb), f"{ENV['max_memory_mb']}={limits.max_memory_mb:g}"
    avail = available_memory_mb()
    if avail is None:
        return None, "unknown"
    return avail / 2, "half of the memory available now"


def _size(mb: float) -> str:
    return f"{mb / 1024:.1f} GB" if mb >= 1024 else f"{mb:.0f} MB"


def horizon_mb(N: int, nx: int, nu: int, dense: bool) -> float:
    """Rough upper bound of the memory one problem of horizon ``N`` builds, in MB."""
    if dense:  # condensed QP: Hessian, prediction and constraint matrices, with copies
        floats = 2 * (N * nu) * (N * nu + 3 * N * nx)
    else:  # stage-wise sparse data and derivative kernels
        floats = 40 * N * (nx + nu) ** 2
    return floats * _FLOAT / 2**20


def check_horizon(N: int, nx: int, nu: int, *, dense: bool, field: str = "horizon.N") -> None:
    """Refuse a horizon above ``max_horizon`` or whose problem data would not fit in memory.

    Raises
    ------
    ConfigError
        Naming ``field``, the limit and the environment variable that raises it.
    """
    limits = current()
    if N > limits.max_horizon:
        raise ConfigError(field, f"N = {N} exceeds the limit of {limits.max_horizon} predicted "
                                 f"states; raise it with {ENV['max_horizon']}={N} if this is "
                                 "intended (the problem data grows like N^2 for QPs)")
    need = horizon_mb(N, nx, nu, dense)
    if need < _SMALL_MB and limits.max_memory_mb is None:
        return
    budget, how = memory_budget_mb(limits)
    if budget is not None and need > budget:
        raise ConfigError(field, f"N = {N} needs about {_size(need)} for the "
                                 f"{'condensed QP' if dense else 'problem data'}, more than the "
                                 f"memory limit of {_size(budget)} ({how}); use a shorter horizon "
                                 f"or raise it with {ENV['max_memory_mb']}=...")


def trajectory_mb(steps: int, nx: int, nu: int, solutions_N: int = 0) -> float:
    """Memory of a stored closed loop of ``steps`` steps (with open-loop solutions of horizon N).

    Per step: the true and the measured state and the disturbance (``3 nx``), the input and
    eight numbers (stage cost, value, two times, iterations, three violations).
    """
    per_step = 3 * nx + nu + 8
    if solutions_N:
        per_step += (solutions_N + 1) * nx + solutions_N * (nu + 1) + 80  # + object overhead
    return 2 * steps * per_step * _FLOAT / 2**20  # x2: the final trimmed copy


def output_mb(steps: int, nx: int, nu: int) -> float:
    """Memory of writing a closed loop of ``steps`` steps as JSON (``hcmpc simulate --out``).

    About :data:`_JSON_BYTES` per number (true and measured state, disturbance,
    input, stage cost, value, iterations, the violations of X1 (twice: also
    ``constraint_violation``), X2 and U, time of each step): the text and the
    Python floats and lists it is built from, all alive while it is written.
    """
    return steps * (3 * nx + nu + 9) * _JSON_BYTES / 2**20


def check_steps(steps: int, nx: int, nu: int, *, solutions_N: int = 0, output: bool = False,
                field: str = "simulation.steps") -> None:
    """Refuse more closed-loop steps than ``max_steps`` or than the memory limit can store.

    ``output``: the run is also written as JSON (:func:`output_mb` is added).

    Raises
    ------
    ConfigError
        Naming ``field``, the limit and the environment variable that raises it.
    """
    limits = current()
    if steps > limits.max_steps:
        raise ConfigError(field, f"{steps} closed-loop steps exceed the limit of "
                                 f"{limits.max_steps}; raise it with {ENV['max_steps']}={steps} "
                                 "if this is intended (a run stops at convergence by default)")
    fit, need, budget, how = _steps_fit(steps, nx, nu, solutions_N, output)
    if fit is not None:
        what = "to store and write as JSON" if output else "to store"
        raise ConfigError(field, f"{steps} closed-loop steps need up to {_size(need)} {what}, "
                                 f"more than the memory limit of {_size(budget)} ({how}; at "
                                 f"most {fit} steps fit); use fewer steps or raise it with "
                                 f"{ENV['max_memory_mb']}=...")


def _steps_fit(steps: int, nx: int, nu: int, solutions_N: int,
               output: bool) -> tuple[int | None, float, float, str]:
    """``(fit, need, budget, how)``: ``fit`` is None when ``steps`` steps fit the memory
    limit (or none is known), else how many do."""
    per_step = trajectory_mb(1, nx, nu, solutions_N) + (output_mb(1, nx, nu) if output else 0.0)
    need = steps * per_step
    if need < _SMALL_MB and current().max_memory_mb is None:
        return None, need, math.inf, ""
    budget, how = memory_budget_mb()
    if budget is None or need <= budget:
        return None, need, math.inf, how
    return int(budget // per_step), need, budget, how



def steps_that_fit(steps: int, nx: int, nu: int, *, solutions_N: int = 0,
                   output: bool = False) -> tuple[int, str] | None:
    """``None`` when a closed loop of ``steps`` steps fits the memory limit, else the most
    steps that do and the sentence a run stopped there reports.

    A run that stops at convergence may end long before ``steps``, so what it
    would write is not refused up front (:func:`check_steps` refuses what it
    stores): :func:`hcmpc.closed_loop.simulate` stops it cleanly, keeping what it
    computed, where one more step would not fit.
    """
    fit, need, budget, how = _steps_fit(steps, nx, nu, solutions_N, output)
    if fit is None:
        return None
    what = "to store and write as JSON" if output else "to store"
    return fit, (f"stopped after {fit} steps: more need more than the memory limit of "
                 f"{_size(budget)} ({how}) {what} ({steps} steps: up to {_size(need)}); raise "
                 f"it with {ENV['max_memory_mb']}=... or ask for fewer steps")
