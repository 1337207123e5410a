"""Common interface of state and input constraints.

A constraint acts on one predicted state ``x_j`` and, for linking constraints
such as the discrete-time CBF condition, also on its predecessor ``x_{j-1}``.
Every constraint can write itself as CasADi expressions ``g(x_prev, x) <= 0``
(the NLP path); affine ones can also write themselves as rows

.. math:: E_{prev} x_{j-1} + E x_j \\le e

which the QP path and the certificates read.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

#: a CasADi symbolic column (SX or MX); CasADi's stubs do not mix the two
Symbolic = Any


@dataclass(frozen=True)
class AffineRows:
    """Rows ``E_prev x_{j-1} + E x_j <= e`` of an affine constraint."""

    E_prev: np.ndarray
    E: np.ndarray
    e: np.ndarray

    @property
    def count(self) -> int:
        return int(self.e.shape[0])

    @property
    def links_previous(self) -> bool:
        return bool(np.any(self.E_prev != 0.0))

    @staticmethod
    def stack(parts: list[AffineRows], dim: int) -> AffineRows:
        if not parts:
            return AffineRows(np.zeros((0, dim)), np.zeros((0, dim)), np.zeros(0))
        return AffineRows(
            np.vstack([p.E_prev for p in parts]),
            np.vstack([p.E for p in parts]),
            np.concatenate([p.e for p in parts]),
        )


class Constraint(ABC):
    """A constraint on a predicted state (optionally linked to the previous one)."""

    #: dimension of the vector it constrains
    dim: int

    @property
    @abstractmethod
    def is_affine(self) -> bool:
        """Whether :meth:`affine_rows` is available."""

    @property
    def links_previous(self) -> bool:
        """Whether the constraint also reads the previous predicted state."""
        return False

    def affine_rows(self) -> AffineRows:
        """Affine description; raises ``TypeError`` for nonlinear constraints."""
        raise TypeError(f"{type(self).__name__} is not affine")

    @abstractmethod
    def expressions(self, x_prev: Symbolic, x: Symbolic) -> Symbolic:
        """CasADi column ``g(x_prev, x)``; the constraint is ``g <= 0``."""

    def residual(self, x: np.ndarray, x_prev: np.ndarray | None = None) -> np.ndarray:
        """Numeric ``g(x_prev, x)``; positive entries are violations."""
        x = np.asarray(x, dtype=float).reshape(-1)
        prev = x if x_prev is None else np.asarray(x_prev, dtype=float).reshape(-1)
        if self.is_affine:
            rows = self.affine_rows()
            return rows.E_prev @ prev + rows.E @ x - rows.e
        sym = ca.SX.sym("x", self.dim)
        sym_prev = ca.SX.sym("xp", self.dim)
        fun = ca.Function("g", [sym_prev, sym], [self.expressions(sym_prev, sym)])
        return np.asarray(fun(prev, x), dtype=float).reshape(-1)

    def violation(self, x: np.ndarray, x_prev: np.ndarray | None = None) -> float:
        """Largest constraint violation (0 when satisfied)."""
        res = self.residual(x, x_prev)
        return float(max(0.0, np.max(res))) if res.size else 0.0

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        """Membership test of a single state (linking terms use ``x_prev = x``)."""
        return self.violation(x) <= tol


def affine_expressions(rows: AffineRows, x_prev: Symbolic, x: Symbolic) -> Symbolic:
    """CasADi expression of affine rows, shared by the affine constraint classes."""
    expr = ca.mtimes(ca.DM(rows.E), x) - ca.DM(rows.e)
    if rows.links_previous:
        expr = expr + ca.mtimes(ca.DM(rows.E_prev), x_prev)
    return expr
