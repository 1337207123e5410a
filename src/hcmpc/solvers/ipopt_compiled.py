"""``ipopt-compiled``: IPOPT on the stage-wise NLP with compiled derivatives.

IPOPT with the compiled ``jac_g``, ``grad_f`` and ``hess_lag`` of
:class:`~hcmpc.transcription.structured.StructuredOCP` (the same NLP as
``fatrop``) and the ``ipopt`` backend's tolerances (1e-10).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import casadi as ca

from hcmpc.problem import OptimalControlProblem
from hcmpc.solution import Status
from hcmpc.solvers.base import Backend
from hcmpc.solvers.codegen import DEFAULT_FLAGS
from hcmpc.solvers.fatrop_ import Buffered, StructuredNLPSolver, build_library
from hcmpc.solvers.ipopt_ import DEFAULT_OPTIONS as IPOPT_DEFAULTS
from hcmpc.solvers.ipopt_ import IPOPT_STATUS, ipopt_options, probe_options
from hcmpc.solvers.ipopt_ import map_status as ipopt_status
from hcmpc.solvers.ipopt_ import rejected as ipopt_rejected
from hcmpc.solvers.options import COMPILER_FLAGS, IPOPT_OPTIONS, Option
from hcmpc.transcription.structured import StructuredOCP

#: the ipopt-compiled backend's own options (IPOPT options as in the ipopt backend)
IPOPT_COMPILED_OPTIONS = {
    "compile": Option("bool", "compile the derivatives to C (default true)", default=True),
    "flags": COMPILER_FLAGS,
}

_IPOPT_WARM: dict[str, Any] = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-4,
}


class IpoptCompiledSolver(StructuredNLPSolver):
    """IPOPT with the compiled stage-wise ``jac_g``, ``grad_f`` and ``hess_lag``.

    Same tolerances as the ``ipopt`` backend (1e-10). Warm starts reuse the
    given states/inputs with a small ``mu_init`` and IPOPT's warm-start bound
    pushes (no multipliers: a :class:`Solution` does not carry them).

    Parameters
    ----------
    problem : OptimalControlProblem
    compile : bool
        Compile the derivatives (default); ``False`` uses them interpreted.
    flags : tuple of str
        Compiler flags.
    **options
        IPOPT options (``"tol"`` or ``"ipopt.tol"``), as in the ``ipopt`` backend.
    """

    backend_name = "ipopt-compiled"

    def __init__(self, problem: OptimalControlProblem, compile: bool = True,
                 flags: tuple[str, ...] = DEFAULT_FLAGS, **options: Any) -> None:
        self.problem = problem
        start = time.perf_counter()
        opts: dict[str, Any] = dict(IPOPT_DEFAULTS)  # the same tolerances as ipopt
        opts.update(options)
        probe_options(self.backend_name, opts)  # an unknown IPOPT option fails before compiling
        self.ocp = StructuredOCP(problem)
        funs = self.ocp.nlp_functions()
        self.library = build_library(self.ocp, "ipopt", funs, compile, tuple(flags))
        self.compiled = self.library is not None
        if self.library is not None:
            derivs = {key: self.library.function(f"hc_{key}")
                      for key in ("jac_g", "grad_f", "hess_lag")}
        else:
            derivs = {key: funs[f"hc_{key}"] for key in ("jac_g", "grad_f", "hess_lag")}
        nlp = self.ocp.nlp_dict()
        try:
            self._cold = ca.nlpsol("hc_ipopt_c", "ipopt", nlp, dict(opts, expand=True, **derivs))
            self._warm = ca.nlpsol("hc_ipopt_w", "ipopt", nlp,
                                   dict(opts, expand=True, **derivs, **_IPOPT_WARM))
        except RuntimeError as err:
            raise ipopt_rejected(self.backend_name, err) from err
        self._setup_buffers()
        self._cold_call = self._bind(self._cold)
        self._warm_call = self._bind(self._warm)
        self.build_time = time.perf_counter() - start

    def _pick(self, warm: bool) -> Buffered:
        return self._warm_call if warm else self._cold_call

    def _raw(self, stats: dict) -> tuple[Status, str, int]:
        raw = str(stats.get("return_status", "unknown"))
        return ipopt_status(raw), raw, int(stats.get("iter_count", 0))


class IpoptCompiledBackend(Backend):
    name = "ipopt-compiled"
    options = IPOPT_COMPILED_OPTIONS
    requires = ("casadi",)
    status_map = IPOPT_STATUS
    passthrough = "ipopt"
    passthrough_options = IPOPT_OPTIONS

    def supports(self, problem: OptimalControlProblem) -> str:
        return ""

    def validate(self, problem: OptimalControlProblem, options: Mapping[str, Any]) -> None:
        opts: dict[str, Any] = dict(IPOPT_DEFAULTS)
        opts.update(ipopt_options(self.name, dict(options), dict(self.options)))
        probe_options(self.name, {k: v for k, v in opts.items() if k not in self.options})

    def build(self, problem: OptimalControlProblem, **options: Any) -> IpoptCompiledSolver:
        return IpoptCompiledSolver(problem, **ipopt_options(self.name, options,
                                                            dict(self.options)))
