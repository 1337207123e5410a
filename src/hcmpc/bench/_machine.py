"""The machine a benchmark ran on, and the memory of this process."""

from __future__ import annotations

import os
import platform
import resource
import sys
from typing import Any


def _rss_mb() -> float:
    """Current resident set size in MB (Linux ``/proc``; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024 if sys.platform != "darwin" else peak / 2**20


def machine_info() -> dict[str, Any]:
    """CPU, cores, affinity, load and the versions of the packages involved."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    from importlib import metadata

    versions: dict[str, str] = {}
    for mod, dist in (("casadi", "casadi"), ("numpy", "numpy"), ("scipy", "scipy"),
                      ("daqp", "daqp"), ("osqp", "osqp"), ("do_mpc", "do-mpc")):
        try:
            versions[mod] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[mod] = "not installed"
    from hcmpc.solvers.codegen import find_compiler

    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "affinity": affinity,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "c_compiler": find_compiler(),
        "versions": versions,
        "load_average": [round(v, 2) for v in os.getloadavg()] if hasattr(os, "getloadavg")
        else None,
    }


#: the environment variables that size BLAS/OpenMP thread pools
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def machine_with_threads() -> dict[str, Any]:
    """:func:`machine_info` plus the BLAS pools' threads and the variables that size them."""
    from hcmpc.execution.runner import blas_threads

    return {**machine_info(), "blas_threads": blas_threads(),
            "thread_variables": {k: os.environ.get(k) for k in THREAD_VARIABLES}}
