"""``daqp-fast``: the DAQP backend with one persistent workspace.

Same condensed QP, active-set recall, diagnosis and solutions as ``daqp``
(:mod:`hcmpc.solvers.daqp_`), built for repeated closed-loop solves: one
``daqp.Model`` workspace is set up once and each DAQP solve only updates the
linear term ``F x0`` and the right-hand side ``w + S x0``. The warm start's
active set (if any) is recalled first and is DAQP's initial working set,
otherwise the solve starts cold, so a result never depends on call history.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.problem import OptimalControlProblem
from hcmpc.solvers.daqp_ import DaqpBackend, DaqpSolver


class DaqpFastSolver(DaqpSolver):
    """Condensed QP in one persistent DAQP workspace."""

    backend_name = "daqp-fast"

    def __init__(self, problem: OptimalControlProblem, **settings: Any) -> None:
        super().__init__(problem, **settings)
        self._model = self._daqp.Model()
        flag, _ = self._model.setup(np.ascontiguousarray(self.qp.H), np.zeros(self.qp.n_var),
                                    self._A, self._bupper, self._blower, self._sense)
        if flag < 0:
            raise ConfigError("solver.backend", f"DAQP could not set up the QP of {problem.name} "
                              f"(exitflag {flag}); the Hessian must be positive definite")
        self._model.settings = dict(self.settings)

    def _daqp_call(self, f: np.ndarray, sense: np.ndarray,
                   settings: dict | None) -> tuple[np.ndarray, float, int, dict]:
        """Update the persistent workspace and solve (in a worker thread for large QPs)."""
        if settings is not None:
            self._model.settings = dict(settings)
        try:
            self._model.update(f=f, bupper=self._bupper, sense=sense)
            v, fval, exitflag, info = self._model.solve()
        finally:
            if settings is not None:
                self._model.settings = dict(self.settings)
        return np.array(v, dtype=float), fval, exitflag, info


class DaqpFastBackend(DaqpBackend):
    name = "daqp-fast"

    def build(self, problem: OptimalControlProblem, **options: Any) -> DaqpFastSolver:
        return DaqpFastSolver(problem, **self.checked_options(options))
