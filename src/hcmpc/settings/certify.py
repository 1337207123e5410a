"""Every setting of :func:`~hcmpc.certificates.certify`, declared once.

:class:`CertifyOptions` is frozen, keyword-only and validated at construction.
The same names are used everywhere: the ``[certify]`` table of a TOML
configuration, the ``hcmpc certify`` and ``hcmpc sweep`` flags
(``--holdability-c`` for ``holdability_c``) and the Python keywords. A
validation error names the Python field; the TOML loader and the CLI report it
under their own names.
"""

from __future__ import annotations

from dataclasses import dataclass

from typing import Any

from hcmpc._validate import as_float, describe
from hcmpc.exceptions import ConfigError
from hcmpc.fields import Settings, setting
from hcmpc.settings.run import SimulationSettings

#: certificate modes
MODES = ("a-priori", "a-posteriori")
#: a priori evidence methods ("auto": exact in 1-D LQ, global for LQ, estimate otherwise)
METHODS = ("auto", "exact", "global", "estimate")
#: ways to obtain delta of eq:VtildeVdiff1
DELTA_METHODS = ("direct", "holdability")
#: readings of the a posteriori denominator rule (docs/reproduction.md)
DISCARD_RULES = ("term", "estimate")
#: the fields whose value is one of a fixed set of names, and those names
CHOICES = {"mode": MODES, "method": METHODS, "delta": DELTA_METHODS, "discard": DISCARD_RULES}
#: the commands that take the certify flags (``export`` certifies what it exports)
COMMANDS = ("certify", "sweep", "export", "config")


def _sigma(name: str, value: Any) -> tuple[float, ...] | str:
    """Four decay rates in (0, 1), or ``"auto"``."""
    if value == "auto":
        return "auto"
    expected = "expected 4 entries (sigma1, sigma2, sigma3, sigma4), got "
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ConfigError(name, expected + describe(value))
    if len(value) != 4:
        raise ConfigError(name, expected + str(len(value)))
    rates = []
    for i, item in enumerate(value):
        rate = as_float(f"{name}[{i}]", item)
        if not 0.0 < rate < 1.0:
            raise ConfigError(f"{name}[{i}]", f"decay rates must lie in (0, 1), got {rate}")
        rates.append(rate)
    return tuple(rates)


@dataclass(frozen=True, kw_only=True)
class CertifyOptions(Settings):
    """Settings of one certification.

    Attributes
    ----------
    mode : {"a-priori", "a-posteriori"}
        Uniform over ``X1`` (Section VI-A) or along the closed loop from ``x0``
        (Section VI-B).
    method : {"auto", "exact", "global", "estimate"}
        A priori evidence. ``exact``: one-dimensional LQ problems (critical-region
        partition, exact extremes). ``global``: LQ problems with polyhedral
        sets in any dimension (explicit partition, proven bounds within
        ``tolerance``). ``estimate``: sampling, for everything else; never
        certified. ``auto`` picks the strongest that applies.
    sigma : (s1, s2, s3, s4), "auto" or None
        Decay rates in (0, 1) for ``C1..C4`` (Assumptions 3-4). ``"auto"`` chooses
        them from the sigma-free extremes to maximise Theorem 1's alpha and
        Theorem 2's omega (:mod:`hcmpc.certificates.decay`; the report notes the
        choice). A posteriori, ``s1, s2`` are estimated along the trajectory and
        ``s3, s4`` are used for Theorem 2.
    delta : {"direct", "holdability"}
        ``delta`` of Theorem 1: eq:VtildeVdiff1 or Proposition 4 (eq:deltaeq).
    holdability_c : float >= 1, optional
        A known local constant ``c`` of eq:eps (computed when omitted).
    epsilon : float > 0, optional
        The radius of eq:eps (Proposition 4).
    threshold : float >= 0
        Pointwise (trajectory, estimate) ratios whose denominator is below it
        are discarded and counted.
    steps : int >= 1, optional
        Closed-loop steps (a posteriori, and for ``J`` at ``x0``); ``None``: the
        ``[simulation] steps`` of the run.
    samples : int >= 1
        i.i.d. uniform samples of ``X1`` for the estimate method.
    confidence : float in (0, 1)
        Confidence of the estimate's probabilistic statement.
    seed : int
        Seed of the sampler.
    tolerance : float > 0
        Global method: largest gap between a proven bound and an attained value.
    time_limit : float > 0
        Global method: seconds for the whole computation; ratios not proven in
        time report the safe side reached so far (or none).
    split : int >= 0
        Global method: ``X1`` is cut by ``split`` hyperplanes through the origin
        (``x_i = 0`` for each coordinate, then ``x_i = x_j`` and ``x_i = -x_j``) into
        its full-dimensional pieces, each a work unit per group of ratios (more
        units for more workers; the bounds stay proven, the cells and witnesses
        may change). At most ``nx**2``.
    unit_cells : int >= 0
        Global method: ``0``, one work unit per group of ratios and part; ``K``,
        balanced units (:mod:`hcmpc.certificates.bounds.balance`): exploration
        units of at most ``K`` cells that hand the rest of their part on, and
        bounding units of their cells (at most ``8 K`` simplices each). The same
        cells and bounds proven within the tolerance; many small units for many
        workers.
    discard : {"term", "estimate"}
        Reading of the a posteriori denominator rule.
    baseline : bool, optional
        Also compute the baseline ``alpha`` of the earlier constraint-horizon
        paper (eq:alpha_LCSS). ``None``: computed where it is cheap (the
        pointwise and exact methods), skipped by the global method, where it
        needs a partition and bounds of its own (:meth:`wants_baseline`).
    simulate : bool
        Simulate the closed loop from ``x0`` and check ``lower <= J <= upper``.
    """

    TABLE = "certify"

    mode: str = setting("a-priori", "a-priori: certificates uniform over X1; a-posteriori: "
                        "along the closed loop from x0", choices=MODES, commands=COMMANDS)
    method: str = setting("auto", "a priori evidence: exact (1-D LQ), global (LQ, polyhedral "
                          "sets, any dimension; proven bounds), estimate (sampled, not a "
                          "guarantee); auto picks the strongest that applies", choices=METHODS,
                          commands=COMMANDS)
    sigma: tuple[float, float, float, float] | str | None = setting(
        None, "decay rates of Assumptions 3-4, each in (0, 1), or 'auto' (chosen to maximise "
        "Theorem 1's alpha and Theorem 2's omega)", kind="floats", length=4, gt=0.0, lt=1.0,
        choices=("auto",), parse=_sigma, metavar="s1,s2,s3,s4|auto",
        unset="none, Theorems 1-2 then report 'not applicable'", commands=COMMANDS)
    delta: str = setting("direct", "delta of eq:VtildeVdiff1: direct evaluation or the "
                         "holdability bound of Proposition 4", choices=DELTA_METHODS,
                         commands=COMMANDS)
    holdability_c: float | None = setting(None, "a known local constant c >= 1 of eq:eps",
                                          kind="float", ge=1.0, metavar="C", unset="computed",
                                          commands=COMMANDS)
    epsilon: float | None = setting(None, "radius of eq:eps, needed by --delta holdability "
                                    "(Proposition 4)", kind="float", gt=0.0, metavar="E",
                                    commands=COMMANDS)
    threshold: float = setting(1e-5, "trajectory/estimate: denominators below it are "
                               "discarded", ge=0.0, metavar="T", commands=COMMANDS)
    steps: int | None = setting(None, "closed-loop steps (a posteriori, and J at x0)",
                                kind="int", ge=1, unset="the run's [simulation] steps")
    samples: int = setting(256, "estimate method: i.i.d. uniform samples of X1", ge=1,
                           metavar="M", commands=COMMANDS)
    confidence: float = setting(0.99, "estimate method: confidence of its probabilistic "
                                "statement", gt=0.0, lt=1.0, metavar="C", commands=COMMANDS)
    seed: int = setting(0, "the estimate method's sampler seed", ge=-(2**31))
    tolerance: float = setting(1e-6, "global method: largest gap between a proven bound and "
                               "an attained value", gt=0.0, metavar="T", commands=COMMANDS)
    time_limit: float = setting(600.0, "global method: seconds for the whole computation",
                                gt=0.0, metavar="S", commands=COMMANDS)
    split: int = setting(0, "global method: cut X1 by K hyperplanes through the origin (x_i = 0, "
                         "then x_i = +-x_j; at most nx**2) into parts, each a work unit per "
                         "group of ratios", ge=0, metavar="K",
                         commands=COMMANDS)
    unit_cells: int = setting(0, "global method: balanced work units of at most K cells "
                              "(exploration units that hand the rest of X1 on, then bounding "
                              "units of their cells); 0: one unit per group of ratios and part",
                              ge=0, le=10**6, metavar="K", commands=COMMANDS)
    discard: str = setting("term", "reading of the a posteriori denominator rule",
                           choices=DISCARD_RULES, commands=COMMANDS)
    baseline: bool | None = setting(
        None, "compute the baseline alpha (eq:alpha_LCSS; N - Ntilde + 1 extra solves per "
        "state); --no-baseline skips it", kind="bool",
        unset="computed, except by the global method (a partition of its own: only when asked)",
        commands=COMMANDS)
    simulate: bool = setting(True, "simulate the closed loop from x0 and check "
                             "lower <= J <= upper")

    def validate(self) -> None:
        if self.mode == "a-posteriori" and self.method != METHODS[0]:
            raise ConfigError("method", (
                f"method {self.method!r} chooses a priori evidence, but mode 'a-posteriori' reads "
                f"the certificates along the closed loop from x0 and would ignore it; use mode "
                f"'a-priori' with it, or leave the method at {METHODS[0]!r}"))

    @property
    def n_steps(self) -> int:
        """Closed-loop steps: ``steps``, else the default of ``[simulation] steps``."""
        return SimulationSettings.field("steps").default if self.steps is None else self.steps

    def wants_baseline(self, method: str) -> bool:
        """Whether evidence ``method`` computes the baseline alpha (``baseline``, else cheap)."""
        return self.baseline if self.baseline is not None else method != "global"

    def with_steps(self, steps: int) -> CertifyOptions:
        """These options with ``steps`` where none is set (the run's closed-loop steps)."""
        return self if self.steps is not None else self.replace(steps=steps)


def field_names() -> tuple[str, ...]:
    """Names of every :class:`CertifyOptions` field (the ``[certify]`` keys)."""
    return CertifyOptions.names()
