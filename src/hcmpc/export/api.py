"""``hcmpc.export(controller, folder)``: write, compile and verify a C controller."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.export.build import CompiledController, compile_library, library_path
from hcmpc.export.csource import write_sources
from hcmpc.export.data import ExportData, SolverSettings, export_data
from hcmpc.export.files import publish, staging, write_new
from hcmpc.export.readme import Problem, readme
from hcmpc.export.options import ExportOptions
from hcmpc.export.selfcheck import CHECK_FILE, check_program
from hcmpc.export.sqp_source import SQPExportData
from hcmpc.export.verify import Verification, refused_state, sample_states, verify
from hcmpc.interrupts import deferred_signals
from hcmpc.progress import progress_callback
from hcmpc.settings.run import SimulationSettings

#: initial states the verification draws from X1 by default
VERIFY_STATES = 5


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote and measured.

    Attributes
    ----------
    folder : Path
    files : tuple of Path
        The sources, ``Makefile``, ``hcmpc_check.c`` (verified exports) and ``README.md``.
    data : ExportData or SQPExportData
        The QP's arrays (linear-quadratic problems) or the SQP's data (nonlinear ones).
    data_hash : str
        SHA-256 of the exported arrays (identifies the controller).
    config_hash : str or None
        SHA-256 of the configuration it came from, when given.
    library : Path or None
        The shared library compiled for the verification.
    verification : Verification or None
    """

    folder: Path
    files: tuple[Path, ...]
    data: ExportData | SQPExportData
    data_hash: str
    config_hash: str | None
    library: Path | None
    verification: Verification | None

    @property
    def passed(self) -> bool:
        """Whether the verification ran and passed."""
        return self.verification is not None and self.verification.passed

    def load(self) -> CompiledController:
        """The compiled controller, called through ``ctypes``."""
        if self.library is None:
            raise ConfigError("verify_export", "the export was not compiled (verify_export=False)")
        if isinstance(self.data, SQPExportData):
            from hcmpc.export.nonlinear import load

            return load(self.library, self.data)
        return CompiledController(self.library, self.data.nx, self.data.nu)


def data_hash(data: ExportData) -> str:
    """SHA-256 over the exported arrays and the solver settings."""
    digest = hashlib.sha256(repr(data.settings).encode())
    for name, values in data.arrays().items():
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(values, dtype=float).tobytes())
    return digest.hexdigest()


def describe(controller: HCMPC | MPC, state_names: Sequence[str] | None = None,
             input_names: Sequence[str] | None = None) -> Problem:
    """What the README says about ``controller``'s problem: sets, bounds, names, dt."""
    problem = controller.problem
    if isinstance(controller, HCMPC):
        sets = [(f"Near-term set X1 (predicted states 1 to {problem.Ntilde})", problem.X1),
                (f"Set X2 (predicted states {problem.Ntilde + 1} to {problem.N})", problem.X2)]
    else:
        sets, first = [], 1
        for seg in problem.schedule.segments:
            sets.append((f"Set {seg.label} (predicted states {first} to "
                         f"{first + seg.length - 1})", seg.constraint))
            first += seg.length
    nx, nu = problem.dynamics.nx, problem.dynamics.nu
    return Problem(sets=sets, inputs=problem.inputs,
                   states=list(state_names or [f"x[{i}]" for i in range(nx)]),
                   input_names=list(input_names or [f"u[{j}]" for j in range(nu)]),
                   dt=getattr(problem.dynamics, "dt", None))


def _checked_steps(controller: HCMPC | MPC, steps: int | None) -> int:
    """The verification's steps (default: ``[simulation] steps``'s); a problem written about a
    setpoint or with an input rate (:mod:`hcmpc.tracking`) is refused."""
    if getattr(controller.problem, "coordinates", None) is not None:
        raise ConfigError("target", "the C export takes the model's own state and input; this "
                          "problem is written about a setpoint or with an input rate "
                          "([target], [cost] S: hcmpc.tracking), which the exported library "
                          "does not map yet: export the problem without them")
    return SimulationSettings.field("steps").default if steps is None else steps


def export(controller: HCMPC | MPC, folder: str | Path, *, report: Any = None,
           states: list[Any] | None = None, x0: Any = None, steps: int | None = None,
           verify_export: bool = True, config_hash: str | None = None,
           settings: SolverSettings | None = None, state_names: Sequence[str] | None = None,
           input_names: Sequence[str] | None = None, progress: Any = None,
           max_iter: int | None = None, time_budget: float = 0.0) -> ExportResult:
    """Write ``controller`` as a C99 library into ``folder``, compile it and verify it.

    A linear-quadratic problem is exported as its condensed QP and the dual
    active-set solver ``hcmpc_ldp.c``; any other (a nonlinear model, a
    non-quadratic cost or non-affine sets) as hcmpc's converged SQP with the
    problem's CasADi kernels (:mod:`hcmpc.export.nonlinear`), verified against the
    Python ``sqp`` controller of the same problem.

    Every file is written into a fresh folder first and moved into ``folder``
    when the export is complete (:mod:`hcmpc.export.files`): a failure or an
    interrupt on the way leaves ``folder`` as it was.

    Parameters
    ----------
    controller : HCMPC or MPC
        Any constraint schedule, polytopic sets, box or polytopic inputs; a
        nonlinear one needs a model CasADi can trace (else :class:`ConfigError`).
    folder : str or Path
        Created if missing; existing files of the same names are replaced (a
        link of such a name is replaced, its target left alone).
    report : CertificationReport, optional
        The certificates of this controller (``certify(mpc, ...)``), copied
        into the README; without one the README says nothing is certified.
    states : list of array_like, optional
        Initial states of the verification (default: :data:`VERIFY_STATES`
        states of ``X1`` drawn by :func:`~hcmpc.export.verify.sample_states`
        around ``x0``), plus one state the controller refuses.
    x0 : array_like, optional
        Reference state of the default verification states.
    steps : int, optional
        Closed-loop steps per verified state (default: the default of
        ``[simulation] steps``, :class:`~hcmpc.settings.run.SimulationSettings`).
    verify_export : bool
        Compile and verify (default); ``False`` only writes the sources.
    config_hash : str, optional
        SHA-256 of the configuration, written into the sources and README.
    settings : SolverSettings, optional
        Settings of the exported QP solver (linear-quadratic problems).
    state_names, input_names : sequence of str, optional
        Names of the states and inputs in the README (default ``x[i]``, ``u[j]``).
    progress : callable, True or None
        ``progress(message, fraction)`` after each stage and verified closed
        loop (``True``: a bar on stderr, :mod:`hcmpc.progress`).
    max_iter : int, optional
        Nonlinear exports: the SQP's iteration cap per step (default: the ``sqp``
        backend's ``max_iter``), for the C and the Python reference alike.
    time_budget : float
        Nonlinear exports: seconds per step, checked before each SQP iteration (0: none).

    Returns
    -------
    ExportResult
    """
    steps = _checked_steps(controller, steps)
    max_iter = ExportOptions.field("max_iter").validate(max_iter)
    time_budget = ExportOptions.field("time_budget").validate(time_budget)
    folder = Path(folder)
    linear = controller.solver.problem.is_linear_quadratic
    if linear and (max_iter is not None or time_budget):
        raise ConfigError("max_iter" if max_iter is not None else "time_budget",
                          "the iteration cap and the time budget are the nonlinear export's "
                          "(a linear-quadratic export's QP solver has its own iteration limit)")
    about = describe(controller, state_names, input_names)
    with progress_callback(progress, "export", "fraction") as tell:
        tell = tell or (lambda message, fraction: None)
        if linear:
            return _export_linear(controller, folder, report, states, x0, steps, verify_export,
                                  config_hash, settings, about, tell)
        from hcmpc.export.nonlinear import export_sqp

        return export_sqp(controller, folder, report=report, states=states, x0=x0,
                          steps=steps, verify_export=verify_export, config_hash=config_hash,
                          about=about, max_iter=max_iter, time_budget=time_budget, tell=tell)


def provenance(problem: str, digest: str, config_hash: str | None) -> tuple[dict[str, str], str]:
    """The hashes an export names (its data's, the config's) and the stamp of its sources."""
    from hcmpc._version import __version__

    hashes = {"data sha256": digest, **({"config sha256": config_hash} if config_hash else {})}
    stamp = (f"generated by hcmpc {__version__} for {problem}; "
             + "; ".join(f"{k} {v}" for k, v in hashes.items()))
    return hashes, stamp


def _export_linear(controller: HCMPC | MPC, folder: Path, report: Any, states: Any, x0: Any,
                   steps: int, verify_export: bool, config_hash: str | None,
                   settings: SolverSettings | None, about: Problem, tell: Any) -> ExportResult:
    """The linear-quadratic export: the condensed QP's data and ``hcmpc_ldp.c``."""
    data = export_data(controller, settings)
    digest = data_hash(data)
    hashes, stamp = provenance(data.problem, digest, config_hash)
    with staging(folder) as tmp:
        tell("writing the sources", 0.0)
        names = [p.name for p in write_sources(tmp, data, stamp)]
        result = None
        if verify_export:
            result = _verified(controller, data, tmp, stamp, states, x0, steps, tell)
            names.append(CHECK_FILE)
        text = readme(data, title=f"Exported HC-MPC controller: {data.problem}", hashes=hashes,
                      problem=about, report=None if report is None else report.to_dict(),
                      verification=result)
        names.append(write_new(tmp / "README.md", text).name)
        with deferred_signals():  # the moves complete before a signal is raised
            publish(tmp, folder)
        tell("written", 1.0)
    library = library_path(folder) if verify_export else None
    return ExportResult(folder=folder, files=tuple(folder / n for n in names), data=data,
                        data_hash=digest, config_hash=config_hash, library=library,
                        verification=result)


def _verified(controller: HCMPC | MPC, data: ExportData, tmp: Path, stamp: str,
              states: list[Any] | None, x0: Any, steps: int, tell: Any) -> Verification:
    """Compile the export in ``tmp``, run the verification, write ``hcmpc_check.c``."""
    tell("compiling the library", 0.05)
    compiled = CompiledController(compile_library(tmp), data.nx, data.nu)
    ref = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    tell("choosing the verification states", 0.1)
    chosen = ([np.asarray(s, dtype=float).reshape(-1) for s in states] if states is not None
              else sample_states(controller, VERIFY_STATES, ref))
    refused = refused_state(controller, chosen[0] if chosen else np.ones(data.nx))
    every = chosen + ([refused] if refused is not None else [])
    result = verify(controller, compiled, every, steps,
                    progress=lambda i, n: tell(f"verifying: closed loop {i + 1} of {n} in C and "
                                               "Python", 0.15 + 0.8 * i / max(n, 1)))
    write_new(tmp / CHECK_FILE, check_program(result, data.nx, data.nu, stamp))
    return result
