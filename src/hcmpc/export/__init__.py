"""Export an HC-MPC controller as a dependency-free C99 library.

:func:`export` writes ``hcmpc_controller.h/.c`` (the condensed QP's data as
constant arrays and ``hcmpc_step``), the solver ``hcmpc_ldp.c/.h``, a
``Makefile`` and a ``README.md`` with the certificates, then compiles the
library with the system's C compiler and runs the same closed loops in C and in
Python (:mod:`hcmpc.export.verify`). A nonlinear problem is exported as hcmpc's
converged SQP instead (:mod:`~hcmpc.export.nonlinear`, :mod:`~hcmpc.export.sqp_source`,
``hcmpc_step.c``). The modules: :mod:`~hcmpc.export.data`
(the QP as a least-distance problem), :mod:`~hcmpc.export.csource` (C text),
:mod:`~hcmpc.export.build` (compiler, ``ctypes``), :mod:`~hcmpc.export.readme`.
"""

from hcmpc.export.api import ExportResult, data_hash, export
from hcmpc.export.build import CompiledController, SQPController, StepResult, compile_library
from hcmpc.export.data import ExportData, SolverSettings, export_data
from hcmpc.export.sqp_source import SQPExportData
from hcmpc.export.verify import TrajectoryCheck, Verification

__all__ = ["CompiledController", "ExportData", "ExportResult", "SQPController", "SQPExportData",
           "SolverSettings", "StepResult",
           "TrajectoryCheck", "Verification", "compile_library", "data_hash", "export",
           "export_data"]
