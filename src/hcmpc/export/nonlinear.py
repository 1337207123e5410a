"""Export a nonlinear HC-MPC controller: hcmpc's converged SQP as dependency-free C.

:func:`export_sqp` (called by :func:`hcmpc.export.export` for a problem that is
not linear-quadratic) builds the Python ``sqp`` controller of the same problem
without its fallback (the reference: the C runs the same SQP,
:mod:`hcmpc.export.sqp_source`), writes the sources into a fresh folder
(:mod:`hcmpc.export.files`), compiles them, runs the same closed loops in C and
in Python (:mod:`hcmpc.export.verify`: inputs and values to
:data:`~hcmpc.export.verify.INPUT_TOL`, statuses equal, iterations compared),
writes ``hcmpc_check.c`` and the README, and moves everything into place.
The verification runs without the time budget (a budget makes the outcome
depend on the machine's load); the iteration cap applies to both sides.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hcmpc.controller import HCMPC, MPC
from hcmpc.exceptions import ConfigError
from hcmpc.export.build import SQPController, compile_library
from hcmpc.export.files import publish, staging, write_new
from hcmpc.export.selfcheck import CHECK_FILE, check_program
from hcmpc.export.sqp_readme import sqp_readme
from hcmpc.export.sqp_source import SOURCES, SQPExportData, sqp_data, traced_solver, \
    write_sqp_sources
from hcmpc.export.verify import Verification, refused_state, sample_states, verify
from hcmpc.interrupts import deferred_signals

#: the reference backend and the option that keeps it from handing a failed solve to IPOPT
BACKEND = "sqp"


def reference_controller(controller: HCMPC | MPC, max_iter: int | None = None) -> HCMPC | MPC:
    """The Python ``sqp`` controller the export mirrors: ``controller``'s problem and, when it
    is an ``sqp`` controller, its options, with ``fallback = False`` (a failed solve is
    reported, as the C reports it) and ``max_iter`` when given.

    Raises
    ------
    ConfigError
        (field ``model``) when the problem's kernels cannot be written as C (a model that
        CasADi cannot trace or generate code for).
    """
    own = getattr(controller, "options", None) if controller.backend == BACKEND else None
    options = {**(own or {}), "fallback": False}
    if max_iter is not None:
        options["max_iter"] = int(max_iter)
    allowed = tuple(getattr(controller, "allow_solver_options", ()) or ())
    try:
        if isinstance(controller, HCMPC):
            ref: HCMPC | MPC = HCMPC(controller.problem, backend=BACKEND, options=options,
                                     allow_solver_options=allowed)
        else:
            ref = MPC(controller.problem, BACKEND, options, allow_solver_options=allowed)
        traced_solver(ref)
    except ConfigError:
        raise
    except Exception as err:  # CasADi refuses to generate code for the model
        raise ConfigError("model", f"the model cannot be exported as C: CasADi could not "
                          f"generate its kernels ({' '.join(str(err).split())[:300]}); write "
                          "the model with CasADi operations (casadi.sin, ...), not Python "
                          "callbacks or external functions") from err
    return ref


def export_sqp(controller: HCMPC | MPC, folder: Any, *, report: Any, states: Any, x0: Any,
               steps: int, verify_export: bool, config_hash: str | None, about: Any,
               max_iter: int | None, time_budget: float, tell: Any) -> Any:
    """Write, compile and verify the nonlinear export (module docstring); an ExportResult."""
    from hcmpc.export.api import ExportResult, provenance
    from hcmpc.export.build import library_path

    ref = reference_controller(controller, max_iter)
    data = sqp_data(traced_solver(ref), time_budget)
    digest = data.digest()
    hashes, stamp = provenance(data.problem, digest, config_hash)
    with staging(folder) as tmp:
        tell("writing the sources", 0.0)
        names = [p.name for p in write_sqp_sources(tmp, data, stamp)]
        result = None
        if verify_export:
            result = _verified(ref, data, tmp, stamp, states, x0, steps, tell)
            names.append(CHECK_FILE)
        text = sqp_readme(data, title=f"Exported nonlinear HC-MPC controller: {data.problem}",
                          hashes=hashes, problem=about,
                          report=None if report is None else report.to_dict(),
                          verification=result)
        names.append(write_new(tmp / "README.md", text).name)
        with deferred_signals():
            publish(tmp, folder)
        tell("written", 1.0)
    return ExportResult(folder=folder, files=tuple(folder / n for n in names), data=data,
                        data_hash=digest, config_hash=config_hash,
                        library=library_path(folder) if verify_export else None,
                        verification=result)


def load(library: Any, data: SQPExportData) -> SQPController:
    """The compiled nonlinear controller at ``library``."""
    return SQPController(library, data.nx, data.nu, data.N)


def nearby_states(controller: HCMPC | MPC, count: int, reference: np.ndarray, seed: int = 0,
                  tries: int = 40) -> list[np.ndarray]:
    """Up to ``count`` random states ``s x0 + e`` (``s`` uniform in [0.25, 1], ``e`` normal with
    deviation 5 % of ``max |x0|``) in ``X1`` at which ``controller`` succeeds (drawn with ``seed``)."""
    from hcmpc.export.verify import _near_term_set

    X1, rng = _near_term_set(controller), np.random.default_rng(seed)
    scale = max(float(np.max(np.abs(reference))), 1e-3)
    found: list[np.ndarray] = []
    for _ in range(tries):
        if len(found) >= count:
            break
        x = reference * rng.uniform(0.25, 1.0) + rng.normal(0.0, 0.05 * scale, reference.size)
        if (X1 is None or X1.contains(x)) and controller.solve(x, check=False).success:
            found.append(x)
    return found


def _verified(ref: HCMPC | MPC, data: SQPExportData, tmp: Any, stamp: str, states: Any,
              x0: Any, steps: int, tell: Any) -> Verification:
    tell("compiling the library", 0.05)
    compiled = load(compile_library(tmp, sources=SOURCES), data)
    compiled.set_limits(data.max_iter, 0.0)  # no time budget: the outcome must not depend on load
    refx = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    tell("choosing the verification states", 0.1)
    from hcmpc.export.api import VERIFY_STATES

    chosen = ([np.asarray(s, dtype=float).reshape(-1) for s in states] if states is not None
              else sample_states(ref, VERIFY_STATES, refx, tries=40))
    if states is None and refx is not None:  # a nonlinear model: random states near x0 too
        chosen += nearby_states(ref, VERIFY_STATES - len(chosen), refx)
    refused = refused_state(ref, chosen[0] if chosen else np.ones(data.nx), any_failure=True)
    every = chosen + ([refused] if refused is not None else [])
    result = verify(ref, compiled, every, steps,
                    progress=lambda i, n: tell(f"verifying: closed loop {i + 1} of {n} in C and "
                                               "Python", 0.15 + 0.8 * i / max(n, 1)))
    # the library stays loaded in this process (result.load() gets the same copy): its defaults back
    compiled.set_limits(data.max_iter, data.time_budget)
    compiled.reset()
    write_new(tmp / CHECK_FILE, check_program(result, data.nx, data.nu, stamp, warm_start=True))
    return result
