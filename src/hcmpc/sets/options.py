"""Budgets and tolerance of the invariant-set recursion, declared once.

The keys of ``[sets.NAME] kind = "invariant"`` (besides ``within``), the
``hcmpc invariant`` flags (``--max-iterations``, ``--max-facets``, ...) and the
keywords of :func:`hcmpc.sets.invariant.control_invariant_set`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings, setting

COMMANDS = ("invariant",)


@dataclass(frozen=True, kw_only=True)
class InvariantSetOptions(Settings):
    """Budgets and tolerance of :func:`~hcmpc.sets.invariant.control_invariant_set`.

    Attributes
    ----------
    max_iterations : int >= 1
        Pre-set iterations before the recursion counts as not converged.
    max_facets : int >= 2
        Largest number of facets of an iterate; beyond it the recursion stops
        and an inner approximation is returned.
    tol : float in [1e-14, 1e-2)
        Feasibility tolerance of every check, relative to ``1 + max |h_X|``.
    inner_iterations : int >= 0
        Steps of the inner recursion from an equilibrium used when the outer
        recursion does not finish (0 disables it).
    """

    TABLE = "sets.NAME"

    max_iterations: int = setting(100, "pre-set iterations before the recursion counts as not "
                                  "converged", ge=1, metavar="K", commands=COMMANDS)
    max_facets: int = setting(200, "largest number of facets of an iterate; beyond it an inner "
                              "approximation is returned", ge=2, metavar="F", commands=COMMANDS)
    tol: float = setting(1e-8, "feasibility tolerance, relative to 1 + max |h| of X", ge=1e-14,
                         lt=1e-2, commands=COMMANDS)
    inner_iterations: int = setting(30, "steps of the inner recursion used when the outer one "
                                    "does not finish; 0 disables it", ge=0, metavar="K",
                                    commands=COMMANDS)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], path: str = "") -> Self:
        """Options from ``{name: value}``; errors name ``path.name``."""
        for name in values:
            if name not in cls.names():
                raise ConfigError(f"{path}.{name}" if path else name,
                                  f"unknown option {name!r}; allowed: {', '.join(cls.names())}")
        try:
            return cls(**values)
        except ConfigError as err:
            raise err.renamed(f"{path}.{err.field}" if path else err.field) from None
