"""Every setting of :func:`~hcmpc.certificates.certify`, declared once.

:class:`CertifyOptions` is frozen, keyword-only and validated at construction.
The same names are used everywhere: the ``[certify]`` table of a TOML
configuration, the ``hcmpc certify`` flags (``--holdability-c`` for
``holdability_c``) and the Python keywords. A validation error names the
Python field; the TOML loader and the CLI report it under their own names.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from hcmpc._validate import as_float, as_int, as_string, describe
from hcmpc.exceptions import ConfigError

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


def _number(name: str, value: Any, *, allow_none: bool = False, **bounds: Any) -> float | None:
    if value is None and allow_none:
        return None
    return as_float(name, value, **bounds)


def _integer(name: str, value: Any, minimum: int, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    return as_int(name, value, minimum)


@dataclass(frozen=True, kw_only=True)
class CertifyOptions:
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
        Closed-loop steps (a posteriori, and for ``J`` at ``x0``); default 200.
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
        Global method: ``X1`` is cut by the hyperplanes ``x_i = 0`` of its first
        ``split`` coordinates into up to ``2**split`` parts, each a work unit per
        group of ratios (more units for more workers; the bounds stay proven,
        the cells and witnesses may change). At most ``nx``.
    discard : {"term", "estimate"}
        Reading of the a posteriori denominator rule.
    baseline : bool
        Also compute the baseline ``alpha`` of the earlier constraint-horizon
        paper (eq:alpha_LCSS).
    simulate : bool
        Simulate the closed loop from ``x0`` and check ``lower <= J <= upper``.
    """

    mode: str = "a-priori"
    method: str = "auto"
    sigma: tuple[float, float, float, float] | str | None = None
    delta: str = "direct"
    holdability_c: float | None = None
    epsilon: float | None = None
    threshold: float = 1e-5
    steps: int | None = None
    samples: int = 256
    confidence: float = 0.99
    seed: int = 0
    tolerance: float = 1e-6
    time_limit: float = 600.0
    split: int = 0
    discard: str = "term"
    baseline: bool = True
    simulate: bool = True

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)
        for name, choices in CHOICES.items():
            as_string(name, getattr(self, name), choices)
        if self.mode == "a-posteriori" and self.method != METHODS[0]:
            raise ConfigError("method", (
                f"method {self.method!r} chooses a priori evidence, but mode 'a-posteriori' reads "
                f"the certificates along the closed loop from x0 and would ignore it; use mode "
                f"'a-priori' with it, or leave the method at {METHODS[0]!r}"))
        if self.sigma == "auto":
            pass  # chosen from the sigma-free extremes (hcmpc.certificates.decay)
        elif self.sigma is not None:
            if isinstance(self.sigma, (str, bytes)) or not hasattr(self.sigma, "__len__"):
                raise ConfigError("sigma", "expected 4 entries (sigma1, sigma2, sigma3, sigma4), "
                                           f"got {describe(self.sigma)}")
            values = tuple(self.sigma)
            if len(values) != 4:
                raise ConfigError("sigma", "expected 4 entries (sigma1, sigma2, sigma3, sigma4), "
                                           f"got {len(values)}")
            rates = []
            for i, value in enumerate(values):
                rate = as_float(f"sigma[{i}]", value)
                if not 0.0 < rate < 1.0:
                    raise ConfigError(f"sigma[{i}]", f"decay rates must lie in (0, 1), got {rate}")
                rates.append(rate)
            set_("sigma", tuple(rates))
        set_("holdability_c", _number("holdability_c", self.holdability_c, ge=1.0,
                                      allow_none=True))
        set_("epsilon", _number("epsilon", self.epsilon, gt=0.0, allow_none=True))
        set_("threshold", _number("threshold", self.threshold, ge=0.0))
        set_("steps", _integer("steps", self.steps, 1, allow_none=True))
        set_("samples", _integer("samples", self.samples, 1))
        set_("confidence", _number("confidence", self.confidence, gt=0.0, lt=1.0))
        as_int("seed", self.seed)
        set_("tolerance", _number("tolerance", self.tolerance, gt=0.0))
        set_("time_limit", _number("time_limit", self.time_limit, gt=0.0))
        set_("split", _integer("split", self.split, 0))
        for name in ("baseline", "simulate"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(name, f"expected true or false, got "
                                        f"{describe(getattr(self, name))}")

    def replace(self, **changes: Any) -> CertifyOptions:
        """A validated copy with ``changes``; unknown names are a :class:`ConfigError`."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            known = ", ".join(f.name for f in dataclasses.fields(self))
            raise ConfigError(min(unknown), f"unknown certify option; known: {known}")
        return dataclasses.replace(self, **changes)

    @property
    def n_steps(self) -> int:
        """Closed-loop steps (``steps`` or the default 200)."""
        return 200 if self.steps is None else self.steps

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


def field_names() -> tuple[str, ...]:
    """Names of every :class:`CertifyOptions` field (the ``[certify]`` keys)."""
    return tuple(f.name for f in dataclasses.fields(CertifyOptions))
