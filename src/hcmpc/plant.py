r"""The system a closed loop simulates: a plant model, a process disturbance and measurement noise.

.. math::

    x_{k+1} = f_p(x_k, u_k) + w_k, \qquad y_k = x_k + v_k, \qquad u_k = \mu(y_k)

(eq:closed-loop-dynamics when ``f_p = f`` and ``w = v = 0``, the nominal loop
the paper's results are about). :class:`PlantSetup` holds the three parts,
checked against the controller's model; :meth:`PlantSetup.streams` gives the
functions one run calls, with fresh seeded generators, so that the same setup
gives the same run (:mod:`hcmpc.settings.plant`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.models.dynamics import Dynamics
from hcmpc.settings.plant import DisturbanceSettings, MeasurementSettings

#: what a plant is: a model, or ``step(x, u) -> x_next``
PlantLike = Dynamics | Callable[[np.ndarray, np.ndarray], np.ndarray]


def _settings(cls: type[DisturbanceSettings] | type[MeasurementSettings], value: Any) -> Any:
    """A settings object from ``None``, a settings object or a mapping of its fields."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        return cls.from_table(value)
    raise ConfigError(cls.TABLE, f"expected {cls.__name__} or a mapping of its fields, got "
                                 f"{type(value).__name__}")


@dataclass(frozen=True)
class Streams:
    """What one run calls: the plant's step and the draws of ``w_k`` and ``v_k`` (``None``:
    zero)."""

    step: Callable[[np.ndarray, np.ndarray], np.ndarray]
    disturbance: Callable[[], np.ndarray] | None
    noise: Callable[[], np.ndarray] | None

    def measure(self, x: np.ndarray) -> np.ndarray:
        """``y = x + v`` (``x`` itself when the measurement is exact)."""
        return x if self.noise is None else x + self.noise()

    def advance(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(f_p(x, u) + w, w)``; ``w`` is ``None`` without disturbance."""
        x_next = np.asarray(self.step(x, u), dtype=float).reshape(-1)
        if self.disturbance is None:
            return x_next, None
        w = self.disturbance()
        return x_next + w, w


@dataclass(frozen=True)
class PlantSetup:
    """The simulated system of a closed loop, checked against the controller's model.

    Attributes
    ----------
    model : Dynamics
        The controller's model.
    plant : Dynamics, callable or None
        The simulated dynamics ``f_p`` (``None``: the model).
    disturbance : DisturbanceSettings
    measurement : MeasurementSettings
    """

    model: Dynamics
    plant: PlantLike | None = None
    disturbance: DisturbanceSettings = DisturbanceSettings()
    measurement: MeasurementSettings = MeasurementSettings()

    @classmethod
    def of(cls, model: Dynamics, plant: PlantLike | None = None, disturbance: Any = None,
           measurement: Any = None) -> PlantSetup:
        """The setup of :func:`hcmpc.simulate`'s arguments (settings objects or mappings).

        Raises
        ------
        ConfigError
            A plant model of other sizes than the model, a plant that is no model and
            not callable, or a disturbance/measurement table that is incomplete or of
            the wrong lengths (named ``disturbance.upper``, ...).
        """
        if plant is not None and not isinstance(plant, Dynamics) and not callable(plant):
            raise ConfigError("plant", f"expected a Dynamics object or step(x, u), got "
                                       f"{type(plant).__name__}")
        if isinstance(plant, Dynamics) and (plant.nx, plant.nu) != (model.nx, model.nu):
            raise ConfigError("plant", f"the plant has (nx, nu) = ({plant.nx}, {plant.nu}) but "
                                       f"the model has ({model.nx}, {model.nu})")
        checked = []
        for kind, value in ((DisturbanceSettings, disturbance), (MeasurementSettings,
                                                                 measurement)):
            settings = _settings(kind, value)
            try:
                checked.append(settings.for_states(model.nx))
            except ConfigError as err:
                raise err.renamed(f"{kind.TABLE}.{err.field}") from None
        return cls(model, plant, checked[0], checked[1])

    @property
    def nominal(self) -> bool:
        """Whether the loop is the model itself, undisturbed and measured exactly."""
        return (self.plant is None and self.disturbance.distribution is None
                and self.measurement.std is None)

    def describe(self) -> str:
        """``"nominal"``, or the parts that differ from the model (one line)."""
        if self.nominal:
            return "nominal"
        parts = []
        if self.plant is not None:
            parts.append("plant: " + (type(self.plant).__name__ if isinstance(self.plant, Dynamics)
                                      else "a step function") + " other than the model")
        if self.disturbance.distribution is not None:
            parts.append(f"disturbance: {self.disturbance.describe()}")
        if self.measurement.std is not None:
            parts.append(f"measurement noise: {self.measurement.describe()}")
        return "; ".join(parts)

    def keywords(self) -> dict[str, Any]:
        """The keywords of :func:`hcmpc.simulate` that run a closed loop on this setup."""
        return {"plant": self.plant, "disturbance": self.disturbance,
                "measurement": self.measurement}

    def streams(self) -> Streams:
        """The step and fresh seeded draws of one run (the same setup: the same run)."""
        plant = self.model if self.plant is None else self.plant
        step = plant.step if isinstance(plant, Dynamics) else plant
        nx = self.model.nx
        return Streams(step, self.disturbance.sampler(nx), self.measurement.sampler(nx))
