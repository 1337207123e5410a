"""Boxes and polytopes (``H x <= h``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hcmpc.exceptions import ConfigError, check_finite
from hcmpc.sets.base import AffineRows, Constraint, affine_expressions


@dataclass(frozen=True, eq=False)
class Box(Constraint):
    """Axis-aligned box ``lower <= x <= upper`` (infinite bounds allowed).

    Parameters
    ----------
    lower, upper : array_like
        Bounds of equal length; ``-inf``/``inf`` mark a missing bound.
    name : str
        Field name used in error messages.
    """

    lower: np.ndarray
    upper: np.ndarray
    name: str = "box"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        try:
            lower = np.asarray(self.lower, dtype=float).reshape(-1)
            upper = np.asarray(self.upper, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise ConfigError(self.name, f"bounds must be numbers: {err}") from err
        if lower.shape != upper.shape:
            raise ConfigError(
                self.name,
                f"lower has {lower.size} entries but upper has {upper.size}; give one "
                "bound per state/input component",
            )
        if lower.size == 0:
            raise ConfigError(self.name, "bounds are empty")
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
            raise ConfigError(self.name, "bounds contain NaN")
        if np.any(lower == np.inf) or np.any(upper == -np.inf):
            raise ConfigError(self.name, "lower may not be +inf and upper may not be -inf")
        bad = np.nonzero(lower > upper)[0]
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                self.name,
                f"lower[{i}] = {lower[i]} > upper[{i}] = {upper[i]}: the box is empty",
            )
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "dim", int(lower.size))

    @property
    def is_affine(self) -> bool:
        return True

    @property
    def is_bounded(self) -> bool:
        return bool(np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper)))

    def affine_rows(self) -> AffineRows:
        eye = np.eye(self.dim)
        keep_u = np.isfinite(self.upper)
        keep_l = np.isfinite(self.lower)
        E = np.vstack([eye[keep_u], -eye[keep_l]])
        e = np.concatenate([self.upper[keep_u], -self.lower[keep_l]])
        return AffineRows(np.zeros_like(E), E, e)

    def expressions(self, x_prev, x):
        return affine_expressions(self.affine_rows(), x_prev, x)

    def as_polytope(self) -> Polytope:
        rows = self.affine_rows()
        return Polytope(rows.E, rows.e, name=self.name)

    def __repr__(self) -> str:
        return f"Box(lower={self.lower.tolist()}, upper={self.upper.tolist()})"


@dataclass(frozen=True, eq=False)
class Polytope(Constraint):
    """Polyhedron ``{x : H x <= h}``.

    Parameters
    ----------
    H : array_like, shape (m, n)
    h : array_like, shape (m,)
    name : str
        Field name used in error messages.
    """

    H: np.ndarray
    h: np.ndarray
    name: str = "polytope"
    dim: int = field(init=False)

    def __post_init__(self) -> None:
        H = check_finite(f"{self.name}.H", self.H)
        h = check_finite(f"{self.name}.h", self.h).reshape(-1)
        if H.ndim == 1:
            H = H.reshape(1, -1)
        if H.ndim != 2 or H.shape[0] != h.size:
            raise ConfigError(
                f"{self.name}.H",
                f"expected shape ({h.size}, n) to match h with {h.size} rows, got {H.shape}",
            )
        if np.any(np.all(H == 0.0, axis=1)):
            raise ConfigError(f"{self.name}.H", "a row of H is all zeros")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "h", h)
        object.__setattr__(self, "dim", int(H.shape[1]))

    @property
    def is_affine(self) -> bool:
        return True

    def affine_rows(self) -> AffineRows:
        return AffineRows(np.zeros_like(self.H), self.H, self.h)

    def expressions(self, x_prev, x):
        return affine_expressions(self.affine_rows(), x_prev, x)

    def is_empty(self) -> bool:
        from scipy.optimize import linprog
        res = linprog(np.zeros(self.dim), A_ub=self.H, b_ub=self.h, bounds=(None, None))
        return res.status == 2

    def is_bounded(self) -> bool:
        """Whether the polytope is bounded (checked with 2n LPs)."""
        from scipy.optimize import linprog
        for i in range(self.dim):
            for sign in (1.0, -1.0):
                c = np.zeros(self.dim)
                c[i] = -sign
                res = linprog(c, A_ub=self.H, b_ub=self.h, bounds=(None, None))
                if res.status == 3:
                    return False
        return True

    def __repr__(self) -> str:
        return f"Polytope(H={self.H.tolist()}, h={self.h.tolist()})"


def polytope_contains(inner: Box | Polytope, outer: Box | Polytope, tol: float = 1e-9) -> tuple[
    bool, str
]:
    """Check ``inner ⊆ outer`` with one LP per row of ``outer``.

    Returns
    -------
    (bool, str)
        Whether the inclusion holds, and which row of ``outer`` fails if not.
    """
    from scipy.optimize import linprog
    outer_rows = outer.affine_rows()
    if isinstance(inner, Box):  # closed form: the sup of a row over a box, no LP
        return _rows_fail(outer_rows, _box_sup(inner, outer_rows.E), tol)
    inner_rows = inner.affine_rows()
    for i in range(outer_rows.count):
        c = -outer_rows.E[i]
        res = linprog(c, A_ub=inner_rows.E, b_ub=inner_rows.e, bounds=(None, None))
        if res.status == 3:
            return False, f"inner set is unbounded along row {i} of the outer set"
        if res.status != 0:
            return False, f"LP for row {i} failed: {res.message}"
        sup = np.full(outer_rows.count, -np.inf)
        sup[i] = -res.fun
        verdict = _rows_fail(outer_rows, sup, tol)
        if not verdict[0]:
            return verdict
    return True, ""


def _box_sup(box: Box, E: np.ndarray) -> np.ndarray:
    """``max_{lower <= x <= upper} E_i x`` for every row ``i`` (``inf`` where unbounded)."""
    up_inf, lo_inf = box.upper == np.inf, box.lower == -np.inf
    pos, neg = np.maximum(E, 0.0), np.minimum(E, 0.0)
    sup = pos @ np.where(up_inf, 0.0, box.upper) + neg @ np.where(lo_inf, 0.0, box.lower)
    unbounded = (pos @ up_inf.astype(float) > 0) | (neg @ lo_inf.astype(float) < 0)
    return np.where(unbounded, np.inf, sup)


def _rows_fail(rows: AffineRows, sup: np.ndarray, tol: float) -> tuple[bool, str]:
    """The first row ``i`` whose supremum ``sup[i]`` over the inner set exceeds ``e_i + tol``."""
    for i in range(rows.count):
        if sup[i] == np.inf:
            return False, f"inner set is unbounded along row {i} of the outer set"
        if sup[i] > rows.e[i] + tol:
            return False, (f"row {i} of the outer set ({rows.E[i].tolist()} x <= {rows.e[i]}) "
                           f"reaches {sup[i]:.6g} on the inner set")
    return True, ""
