"""The sweep's optional dependencies (pandas for data frames, dask for clusters).

:func:`optional` imports one, or raises :class:`OptionalDependencyError` naming the
``hcmpc[extra]`` that installs it.
"""

from __future__ import annotations

from typing import Any

from hcmpc.exceptions import HCMPCError


class OptionalDependencyError(HCMPCError, ImportError):
    """An optional package (pandas, dask) is needed and not installed; the message names the extra."""


def optional(module: str, extra: str, feature: str) -> Any:
    """Import ``module`` or raise :class:`OptionalDependencyError` naming ``hcmpc[extra]``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name is None or not module.startswith(err.name):
            raise
        raise OptionalDependencyError(
            f"{feature} needs the package {err.name!r}, which is not installed; install it with "
            f"pip install 'hcmpc[{extra}]'") from err
