"""The backend registry: every backend's name, module and declared :class:`Capabilities`.

Nothing here imports a backend's module or its solver package: the CLI's
choices, the bench rows, the automatic auxiliary backend and the
certificates' refusal of approximate solvers are all computed from these
declarations (:func:`backends_with`); :func:`get_backend` imports a backend
when it is asked for.
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hcmpc.exceptions import BackendUnavailableError, ConfigError

if TYPE_CHECKING:
    from hcmpc.problem import OptimalControlProblem
    from hcmpc.solvers.base import Backend


@dataclass(frozen=True)
class Capabilities:
    """What a backend can do, declared once, readable without importing its package.

    Every list of backends (CLI help, bench rows, the automatic auxiliary
    backend, the certificates' refusal of approximate solvers) is computed
    from these declarations (:func:`backends_with`); one meta-test checks each
    backend against its own (``tests/solvers/test_contracts.py``).

    Attributes
    ----------
    converged : bool
        Its solutions are converged optima (``False``: approximate iterates, as
        real-time iteration returns; certificates refuse them).
    linear_only : bool
        Linear-quadratic problems only (the QP backends).
    compiles : bool
        Generates and compiles C code (needs a C compiler; see the backend's docs
        for what happens without one).
    initial_guess : bool
        Starts each solve from the warm start's trajectories (NLP solvers, OSQP);
        ``False``: it reads only the warm start's active set.
    install_hint : str
        How to install what it needs.
    extra : str or None
        The ``pip install 'hcmpc[EXTRA]'`` extra that brings its package
        (``None``: a base dependency).
    soft_sets : bool
        Solves problems with soft sets (``[sets.X1] soft = true``): slack variables with
        an L1 exact penalty (:mod:`hcmpc.sets.soft`); others refuse such a problem.
    """

    converged: bool = True
    linear_only: bool = False
    compiles: bool = False
    initial_guess: bool = True
    install_hint: str = ""
    extra: str | None = None
    soft_sets: bool = False


@dataclass(frozen=True)
class _Entry:
    module: str
    cls: str
    capabilities: Capabilities


_CASADI = "pip install casadi"
_REGISTRY: dict[str, _Entry] = {
    "daqp": _Entry("hcmpc.solvers.daqp_", "DaqpBackend", Capabilities(
        linear_only=True, initial_guess=False, install_hint="pip install daqp",
        soft_sets=True)),
    "daqp-fast": _Entry("hcmpc.solvers.daqp_fast", "DaqpFastBackend", Capabilities(
        linear_only=True, initial_guess=False, install_hint="pip install daqp")),
    "osqp": _Entry("hcmpc.solvers.osqp_", "OsqpBackend", Capabilities(
        linear_only=True, install_hint='pip install "hcmpc[osqp]"', extra="osqp",
        soft_sets=True)),
    "ipopt": _Entry("hcmpc.solvers.ipopt_", "IpoptBackend", Capabilities(
        install_hint=_CASADI, soft_sets=True)),
    "ipopt-compiled": _Entry("hcmpc.solvers.ipopt_compiled", "IpoptCompiledBackend",
                             Capabilities(compiles=True, install_hint=_CASADI)),
    "fatrop": _Entry("hcmpc.solvers.fatrop_", "FatropBackend", Capabilities(
        compiles=True, install_hint=f"{_CASADI} (a build with the fatrop plugin, >= 3.6.4)")),
    "sqp": _Entry("hcmpc.solvers.sqp", "SQPBackend", Capabilities(
        compiles=True, install_hint=f"{_CASADI} (with its HPIPM) and a C compiler (gcc or cc)")),
    "rti": _Entry("hcmpc.solvers.rti", "RTIBackend", Capabilities(
        converged=False, compiles=True,
        install_hint=f"{_CASADI} (a build with the hpipm plugin)")),
    "export-c": _Entry("hcmpc.export.backend", "ExportedBackend", Capabilities(
        linear_only=True, compiles=True, initial_guess=False,
        install_hint="install a C compiler (cc, gcc or clang) on PATH")),
}


def converged_nlp_backends() -> tuple[str, ...]:
    """The converged backends that solve nonlinear problems (declaration order)."""
    return tuple(backends_with(converged=True, linear_only=False))


def fallback_backends() -> tuple[str, ...]:
    """Converged NLP backends that need no fallback themselves: what ``rti`` and ``sqp`` use
    for their converged (initial and fallback) solves (``init_backend``)."""
    return tuple(b for b in converged_nlp_backends() if b != "sqp")


def declared(name: str) -> Capabilities | None:
    """The declared capabilities of ``name``, or ``None`` for a name not registered."""
    entry = _REGISTRY.get(name)
    return None if entry is None else entry.capabilities


def register_backend(name: str, module: str, cls: str,
                     capabilities: Capabilities | None = None) -> None:
    """Register a backend class ``module:cls`` under ``name``, with what it can do."""
    _REGISTRY[name] = _Entry(module, cls, capabilities or Capabilities())


def backend_names() -> list[str]:
    """Names of all registered backends (installed or not), sorted."""
    return sorted(_REGISTRY)


def capabilities(name: str) -> Capabilities:
    """The declared capabilities of backend ``name`` (nothing is imported).

    Raises
    ------
    BackendUnavailableError
        Unknown name (the message lists the known ones).
    """
    if name not in _REGISTRY:
        raise BackendUnavailableError(
            f"unknown backend {name!r}; available: {', '.join(backend_names())}")
    return _REGISTRY[name].capabilities


def backends_with(**wanted: Any) -> list[str]:
    """Registered backends whose :class:`Capabilities` have every ``field=value`` given, in
    declaration order (``backends_with(converged=True, linear_only=False)``: the converged NLP
    backends; ``backends_with()``: all)."""
    fields = Capabilities.__dataclass_fields__
    unknown = sorted(set(wanted) - set(fields))
    if unknown:
        raise ConfigError(unknown[0], f"not a backend capability; known: {', '.join(fields)}")
    return [name for name, entry in _REGISTRY.items()
            if all(getattr(entry.capabilities, k) == v for k, v in wanted.items())]


def get_backend(name: str) -> Backend:
    """Instantiate the backend registered as ``name``.

    Raises
    ------
    BackendUnavailableError
        Unknown name (the message lists the known ones) or missing package
        (the message says what to install).
    """
    if name not in _REGISTRY:
        raise BackendUnavailableError(
            f"unknown backend {name!r}; available: {', '.join(backend_names())}"
        )
    entry = _REGISTRY[name]
    try:
        module = importlib.import_module(entry.module)
    except ImportError as err:
        raise BackendUnavailableError(
            f"backend {name!r} needs a package that is not installed ({err}); "
            f"install it with: {entry.capabilities.install_hint}"
        ) from err
    backend = getattr(module, entry.cls)()
    missing = [m for m in backend.requires if importlib.util.find_spec(m) is None]
    if missing:
        raise BackendUnavailableError(
            f"backend {name!r} needs {', '.join(missing)}, which is not installed; install it "
            f"with: {entry.capabilities.install_hint}")
    return backend


#: the auxiliary backend of a nonlinear problem's certificates when it can be built
#: (:func:`hcmpc.controller.auto_aux_backend`)
AUX_NLP_BACKEND = "sqp"
#: how the auxiliary backend is chosen when none is given (help texts, configuration reference)
AUX_BACKEND_DEFAULT = (f"{AUX_NLP_BACKEND} for nonlinear problems where a C compiler and "
                       "CasADi's HPIPM are available and the backend is a converged NLP one, "
                       "else the backend")


#: the backend of a problem when none is given: linear-quadratic, and otherwise
DEFAULT_LQ_BACKEND, DEFAULT_NLP_BACKEND = "daqp", "ipopt"
#: how the backend is chosen when none is given (help texts, configuration reference)
BACKEND_DEFAULT = (f"{DEFAULT_LQ_BACKEND} for linear-quadratic problems, else "
                   f"{DEFAULT_NLP_BACKEND}")


def default_backend(problem: OptimalControlProblem) -> str:
    """``daqp`` for linear-quadratic problems, ``ipopt`` otherwise (:data:`BACKEND_DEFAULT`)."""
    return DEFAULT_LQ_BACKEND if problem.is_linear_quadratic else DEFAULT_NLP_BACKEND
