"""The certify flags, declared once: ``hcmpc certify`` and ``hcmpc sweep`` read the same table.

Every :class:`~hcmpc.settings.certify.CertifyOptions` field that changes
what a certification computes has one :class:`CertifyFlag` here: its help
sentence, metavar and, for a boolean that is on by default, the ``--no-``
spelling. The flag's name (``--holdability-c`` for ``holdability_c``), its
type and choices and the default shown in its help are derived from the
field itself, so no default is written twice. :func:`add_certify_flags`
registers them on a command's parser and :func:`certify_overrides` turns
the parsed values into the ``[certify]`` table of config overrides (``None``
for a flag not given, so the config's value stays).
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hcmpc.settings.certify import CHOICES, CertifyOptions

#: the config table the flags override
TABLE = "certify"


@dataclass(frozen=True)
class CertifyFlag:
    """How one :class:`~hcmpc.settings.certify.CertifyOptions` field appears on the CLI.

    Attributes
    ----------
    field : str
        The option's name (also the ``[certify]`` TOML key and the Python keyword).
    help : str
        One sentence; the default is appended from the field's declaration.
    metavar : str, optional
        Placeholder of the value in the usage line.
    unset : str
        How the help names a default of ``None`` (or, for ``negate``, the default).
    negate : bool
        A boolean field whose default is true: the flag is ``--no-<field>`` and sets false.
    """

    field: str
    help: str
    metavar: str | None = None
    unset: str = "none"
    negate: bool = False

    @property
    def flag(self) -> str:
        """The flag's spelling (``--time-limit``, ``--no-baseline``)."""
        return ("--no-" if self.negate else "--") + self.field.replace("_", "-")

    @property
    def dest(self) -> str:
        """Attribute of the parsed namespace (``no_baseline`` for a negated flag)."""
        return ("no_" if self.negate else "") + self.field

    @property
    def default(self) -> Any:
        """The field's default, read from :class:`CertifyOptions`."""
        return _FIELDS[self.field].default


_FIELDS = {f.name: f for f in dataclasses.fields(CertifyOptions)}

#: every certify flag (order: as ``--help`` lists them)
CERTIFY_FLAGS = (
    CertifyFlag("mode", "a-priori: certificates uniform over X1; a-posteriori: along the closed "
                        "loop from x0"),
    CertifyFlag("method", "a priori evidence: exact (1-D LQ), global (LQ, polyhedral sets, any "
                          "dimension; proven bounds), estimate (sampled, not a guarantee); auto "
                          "picks the strongest that applies"),
    CertifyFlag("sigma", "decay rates of Assumptions 3-4, each in (0, 1), or 'auto' (chosen to "
                         "maximise Theorem 1's alpha and Theorem 2's omega)",
                metavar="s1,s2,s3,s4|auto", unset="none, Theorems 1-2 then report 'not "
                                                  "applicable'"),
    CertifyFlag("delta", "delta of eq:VtildeVdiff1: direct evaluation or the holdability bound of "
                         "Proposition 4"),
    CertifyFlag("holdability_c", "a known local constant c >= 1 of eq:eps", metavar="C",
                unset="computed"),
    CertifyFlag("epsilon", "radius of eq:eps, needed by --delta holdability (Proposition 4)",
                metavar="E"),
    CertifyFlag("tolerance", "global method: largest gap between a proven bound and an attained "
                             "value", metavar="T"),
    CertifyFlag("time_limit", "global method: seconds for the whole computation", metavar="S"),
    CertifyFlag("split", "global method: cut X1 along its first K coordinates into up to 2**K "
                         "parts, each a work unit per group of ratios", metavar="K"),
    CertifyFlag("samples", "estimate method: i.i.d. uniform samples of X1", metavar="M"),
    CertifyFlag("confidence", "estimate method: confidence of its probabilistic statement",
                metavar="C"),
    CertifyFlag("threshold", "trajectory/estimate: denominators below it are discarded",
                metavar="T"),
    CertifyFlag("discard", "reading of the a posteriori denominator rule"),
    CertifyFlag("baseline", "skip the baseline alpha (eq:alpha_LCSS; N - Ntilde + 1 extra solves "
                            "per state)", unset="computed", negate=True),
)
#: fields without a certify flag, and why (``steps`` is ``--steps``, the closed loop's)
NO_FLAG = {"steps": "the closed-loop steps: --steps sets [simulation] steps, which certify uses",
           "seed": "the sampler's seed: [certify] seed in the config or the Python keyword",
           "simulate": "whether to simulate from x0: [certify] simulate or the Python keyword"}


def flag_of(field: str) -> str | None:
    """The flag of ``[certify] field`` (``None``: it has none)."""
    return next((f.flag for f in CERTIFY_FLAGS if f.field == field), None)


def _scalar_type(field: str) -> type | None:
    """``int`` or ``float`` for a numeric field (from its annotation), else ``None``."""
    hint = typing.get_type_hints(CertifyOptions)[field]
    args = set(typing.get_args(hint)) or {hint}
    return int if int in args else float if float in args else None


def _shown(flag: CertifyFlag) -> str:
    value = flag.default
    if value is None or flag.negate:
        return flag.unset
    return f"{value:g}" if isinstance(value, float) else str(value)


def add_certify_flags(parser: argparse.ArgumentParser) -> None:
    """Register every flag of :data:`CERTIFY_FLAGS` on ``parser``."""
    for flag in CERTIFY_FLAGS:
        text = f"{flag.help} (default: the config's [certify] {flag.field}, else {_shown(flag)})"
        if flag.negate:
            parser.add_argument(flag.flag, dest=flag.dest, action="store_true", help=text)
            continue
        kwargs: dict[str, Any] = {"dest": flag.dest, "default": None, "help": text}
        if flag.field in CHOICES:
            kwargs["choices"] = CHOICES[flag.field]
        else:
            kwargs["metavar"] = flag.metavar
            kind = _scalar_type(flag.field)
            if kind is not None:
                kwargs["type"] = kind
        parser.add_argument(flag.flag, **kwargs)


def _value(flag: CertifyFlag, raw: Any) -> Any:
    if flag.negate:
        return False if raw else None
    if flag.field == "sigma" and raw not in (None, "auto"):
        from hcmpc.cli._simulate import parse_floats

        return parse_floats(flag.flag, raw)
    return raw


def certify_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The ``[certify]`` overrides of the parsed flags (``None``: not given on the command line)."""
    return {flag.field: _value(flag, getattr(args, flag.dest, None)) for flag in CERTIFY_FLAGS}


def special_flags() -> Mapping[tuple[str, str], str]:
    """``(table, key) -> flag`` where the flag is not ``--`` + the key with dashes."""
    return {(TABLE, f.field): f.flag for f in CERTIFY_FLAGS if f.negate}
