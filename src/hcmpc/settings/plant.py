"""The ``[disturbance]`` and ``[measurement]`` tables: what the closed loop's plant adds.

A closed loop of :func:`hcmpc.simulate` advances the *plant*

.. math::

    x_{k+1} = f_p(x_k, u_k) + w_k, \\qquad y_k = x_k + v_k, \\qquad u_k = \\mu(y_k),

where ``f_p`` is the ``[plant]`` model (default: the controller's own model,
eq:closed-loop-dynamics), ``w_k`` the additive process disturbance of
:class:`DisturbanceSettings` and ``v_k`` the measurement noise of
:class:`MeasurementSettings`; the controller acts on the measured ``y_k``.
Both draw from their own seeded :class:`numpy.random.Generator`, so a run is
reproducible. The paper's results assume the nominal loop (``f_p = f``,
``w = v = 0``); see docs/disturbances.md.

Each field is checked on its own and against the fields given beside it
(``lower <= upper``, a ``kind`` that matches its keys); what needs the number
of states (the lengths, a complete table) is checked by :meth:`for_states`,
which the config loader calls at load time and :func:`hcmpc.simulate` before
the loop starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings, setting

#: commands whose closed loop has a plant (the flags of these tables)
LOOPS = ("simulate", "certify", "config")
#: the stream of each table in the seed sequence (so equal seeds give independent draws)
_STREAMS = {"disturbance": 0, "measurement": 1}


def _rng(seed: int, table: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_STREAMS[table],)))


def _sized(table: str, name: str, value: tuple[float, ...] | None, nx: int) -> np.ndarray:
    if value is None:
        raise ConfigError(name, f"missing required key {name!r} in [{table}]")
    if len(value) != nx:
        raise ConfigError(name, f"expected {nx} entries (one per state, nx = {nx}), got "
                                f"{len(value)}")
    return np.asarray(value, dtype=float)


@dataclass(frozen=True, kw_only=True)
class DisturbanceSettings(Settings):
    """The ``[disturbance]`` table: an additive process disturbance ``w_k`` on the plant.

    ``x_{k+1} = f_p(x_k, u_k) + w_k`` with ``w_k`` independent and identically
    distributed: uniform in the box ``[lower, upper]`` or Gaussian with
    standard deviations ``std`` (independent per state).

    Attributes
    ----------
    kind : str, optional
        ``"uniform"`` (needs ``lower`` and ``upper``) or ``"gaussian"`` (needs
        ``std``); inferred from the keys when not given; ``None`` with no key: no
        disturbance.
    lower, upper : array of numbers, optional
        The box of a uniform disturbance, one finite bound per state, ``lower <= upper``.
    std : array of numbers, optional
        Standard deviation of a Gaussian disturbance, one per state, ``>= 0``.
    seed : int >= 0
        Seed of the disturbance's own random generator (reproducible runs).
    """

    TABLE = "disturbance"

    kind: str | None = setting(None, "disturbance distribution: uniform (lower, upper) or "
                               "gaussian (std)", kind="str", choices=("uniform", "gaussian"),
                               unset="inferred from the keys; none without keys",
                               flag="--disturbance-kind", dest="disturbance_kind",
                               commands=LOOPS)
    lower: tuple[float, ...] | None = setting(None, "lower bounds of a uniform disturbance, one "
                                              "per state", kind="floats", metavar="a,b,...",
                                              flag="--disturbance-lower",
                                              dest="disturbance_lower", commands=LOOPS)
    upper: tuple[float, ...] | None = setting(None, "upper bounds of a uniform disturbance, one "
                                              "per state", kind="floats", metavar="a,b,...",
                                              flag="--disturbance-upper",
                                              dest="disturbance_upper", commands=LOOPS)
    std: tuple[float, ...] | None = setting(None, "standard deviations of a Gaussian "
                                            "disturbance, one per state", kind="floats", ge=0.0,
                                            metavar="a,b,...", flag="--disturbance-std",
                                            dest="disturbance_std", commands=LOOPS)
    seed: int = setting(0, "seed of the disturbance's random generator", ge=0,
                        flag="--disturbance-seed", dest="disturbance_seed", commands=LOOPS)

    def validate(self) -> None:
        if self.lower is not None and self.upper is not None:
            if len(self.lower) != len(self.upper):
                raise ConfigError("upper", f"expected {len(self.lower)} entries (as lower), got "
                                           f"{len(self.upper)}")
            for i, (lo, hi) in enumerate(zip(self.lower, self.upper)):
                if lo > hi:
                    raise ConfigError(f"lower[{i}]", f"lower bound {lo:g} > upper bound {hi:g}")
        box = self.lower is not None or self.upper is not None
        if self.kind == "gaussian" and box:
            raise ConfigError("lower" if self.lower is not None else "upper",
                              'a gaussian disturbance takes std, not lower/upper (or write '
                              'kind = "uniform")')
        if self.std is not None and (self.kind == "uniform" or box):
            raise ConfigError("std", 'a uniform disturbance takes lower and upper, not std (or '
                                     'write kind = "gaussian")')

    @property
    def distribution(self) -> str | None:
        """``"uniform"``, ``"gaussian"``, or ``None`` (no disturbance): ``kind`` or inferred."""
        if self.kind is not None:
            return self.kind
        if self.lower is not None or self.upper is not None:
            return "uniform"
        return "gaussian" if self.std is not None else None

    def for_states(self, nx: int) -> DisturbanceSettings:
        """``self`` checked for ``nx`` states: complete and of the right lengths.

        Raises
        ------
        ConfigError
            A key the distribution needs is missing, or has not ``nx`` entries.
        """
        if self.distribution == "uniform":
            for name in ("lower", "upper"):  # finite: every number of a field is
                _sized(self.TABLE, name, getattr(self, name), nx)
        elif self.distribution == "gaussian":
            _sized(self.TABLE, "std", self.std, nx)
        return self

    def sampler(self, nx: int) -> Any:
        """``draw() -> w_k``, a fresh seeded stream (``None``: no disturbance)."""
        kind = self.for_states(nx).distribution
        if kind is None:
            return None
        rng = _rng(self.seed, self.TABLE)
        if kind == "uniform":
            lower, upper = np.asarray(self.lower, float), np.asarray(self.upper, float)
            return lambda: rng.uniform(lower, upper)
        std = np.asarray(self.std, dtype=float)
        return lambda: rng.normal(0.0, std)

    def describe(self) -> str:
        """One line: the distribution and its parameters, or ``"none"``."""
        kind = self.distribution
        if kind == "uniform":
            return f"uniform in [{list(self.lower or ())}, {list(self.upper or ())}] " \
                   f"(seed {self.seed})"
        if kind == "gaussian":
            return f"gaussian, std {list(self.std or ())} (seed {self.seed})"
        return "none"


@dataclass(frozen=True, kw_only=True)
class MeasurementSettings(Settings):
    """The ``[measurement]`` table: Gaussian noise ``v_k`` on the state the controller reads.

    The controller solves at ``y_k = x_k + v_k``; the plant moves on from the
    true ``x_k``.

    Attributes
    ----------
    std : array of numbers, optional
        Standard deviation of the noise, one per state, ``>= 0`` (``None``: the
        state is measured exactly).
    seed : int >= 0
        Seed of the noise's own random generator (independent of the
        disturbance's, even for the same seed).
    """

    TABLE = "measurement"

    std: tuple[float, ...] | None = setting(None, "standard deviations of the measurement "
                                            "noise, one per state", kind="floats", ge=0.0,
                                            unset="exact measurement", metavar="a,b,...",
                                            flag="--measurement-std", dest="measurement_std",
                                            commands=LOOPS)
    seed: int = setting(0, "seed of the measurement noise's random generator", ge=0,
                        flag="--measurement-seed", dest="measurement_seed", commands=LOOPS)

    def for_states(self, nx: int) -> MeasurementSettings:
        """``self`` checked for ``nx`` states (``std`` has ``nx`` entries)."""
        if self.std is not None:
            _sized(self.TABLE, "std", self.std, nx)
        return self

    def sampler(self, nx: int) -> Any:
        """``draw() -> v_k``, a fresh seeded stream (``None``: exact measurement)."""
        if self.for_states(nx).std is None:
            return None
        rng, std = _rng(self.seed, self.TABLE), np.asarray(self.std, dtype=float)
        return lambda: rng.normal(0.0, std)

    def describe(self) -> str:
        return "exact" if self.std is None else f"gaussian, std {list(self.std)} (seed {self.seed})"
