"""Where independent work runs, and the store that lets a run resume (one engine).

:func:`~hcmpc.execution.runner.run` evaluates the tasks of a
:class:`~hcmpc.execution.runner.Job` in this process, on a local process pool
or on a Dask cluster, as :class:`~hcmpc.settings.ExecutionOptions` says;
:class:`~hcmpc.execution.store.Store` is the append-only JSON-lines file of
finished work that sweeps (``--out``) and certifications (``--checkpoint``)
resume from. This package imports only hcmpc's low modules (no sweep,
certificates, config or CLI), so both of them can use it.
"""

from hcmpc.execution.runner import Job, cpu_count, run
from hcmpc.execution.store import Sink, Store
from hcmpc.settings.execution import ExecutionOptions

__all__ = ["ExecutionOptions", "Job", "Sink", "Store", "cpu_count", "run"]
