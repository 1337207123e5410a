"""Backend options declared as data and checked in one place.

Each backend lists its options as :class:`Option` entries (kind, default,
documentation). :func:`check_options` rejects unknown names and wrong types
with a :class:`~hcmpc.exceptions.ConfigError` naming ``solver.options.<name>``,
instead of letting a backend coerce (``int(2.5)``), iterate (a string where a
tuple of flags is expected) or silently fall back. Pass-through families
(``"ipopt.<name>"``, ``"fatrop.<name>"``) are checked against a table of known
names where there is one, and otherwise must be a number or a string.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hcmpc.exceptions import ConfigError

#: option kinds and the Python values they accept
KINDS = ("float", "int", "bool", "str", "flags", "dict", "number-or-str")


@dataclass(frozen=True)
class Option:
    """One backend option.

    Attributes
    ----------
    kind : str
        ``"float"`` (a finite real; ints accepted), ``"int"``, ``"bool"``,
        ``"str"``, ``"flags"`` (a list or tuple of strings), ``"dict"`` or
        ``"number-or-str"`` (a pass-through value).
    doc : str
        What the option does.
    positive : bool
        Require a value > 0 (numbers only).
    choices : tuple of str
        Allowed values of a ``"str"`` option (empty: any).
    default : object
        The value used when the option is not given (``None``: decided by the
        backend or the solver package, as ``doc`` says).
    """

    kind: str
    doc: str = ""
    positive: bool = False
    choices: tuple[str, ...] = ()
    default: Any = None


def _type_error(name: str, expected: str, value: Any) -> ConfigError:
    return ConfigError(f"solver.options.{name}",
                       f"expected {expected}, got {value!r} ({type(value).__name__})")


def check_value(name: str, spec: Option, value: Any) -> Any:
    """``value`` converted to the option's kind, or a :class:`ConfigError`."""
    kind = spec.kind
    if kind in ("float", "int", "number-or-str"):
        if kind == "number-or-str" and isinstance(value, str):
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _type_error(name, {"float": "a number", "int": "an integer"}.get(
                kind, "a number or a string"), value)
        if kind == "int" and not isinstance(value, int):
            raise _type_error(name, "an integer", value)
        if not math.isfinite(value):
            raise _type_error(name, "a finite number", value)
        if spec.positive and not value > 0:
            raise ConfigError(f"solver.options.{name}", f"expected a value > 0, got {value!r}")
        return float(value) if kind == "float" else value
    if kind == "bool":
        if not isinstance(value, bool):
            raise _type_error(name, "true or false", value)
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise _type_error(name, "a string", value)
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"solver.options.{name}",
                              f"expected one of {list(spec.choices)}, got {value!r}")
        return value
    if kind == "flags":
        if isinstance(value, str) or not isinstance(value, (list, tuple)) \
                or not all(isinstance(v, str) for v in value):
            raise _type_error(name, 'a list of strings such as ["-O2"]', value)
        return tuple(value)
    if kind == "dict":
        if not isinstance(value, Mapping):
            raise _type_error(name, "a table (dict)", value)
        return dict(value)
    raise ValueError(f"unknown option kind {kind!r}")  # pragma: no cover - table error


def check_options(backend: str, given: Mapping[str, Any], table: Mapping[str, Option],
                  passthrough: str | None = None,
                  passthrough_table: Mapping[str, Option] | None = None) -> dict[str, Any]:
    """Checked options of ``backend``: ``{name: value}`` for the names in ``given``.

    Parameters
    ----------
    backend : str
        Backend name, for messages.
    given : mapping
        The user's options.
    table : mapping of str to Option
        The backend's own options.
    passthrough : str, optional
        Prefix (``"ipopt"``) of options handed to the solver package unchanged:
        ``"<prefix>.<name>"``; ``passthrough_table`` types the known ones.

    Raises
    ------
    ConfigError
        Unknown name (the message lists the known ones) or wrong type.
    """
    out: dict[str, Any] = {}
    unknown = []
    for name, value in given.items():
        if name in table:
            out[name] = check_value(name, table[name], value)
        elif passthrough and isinstance(name, str) and name.startswith(passthrough + "."):
            key = name.split(".", 1)[1]
            spec = (passthrough_table or {}).get(key, Option("number-or-str"))
            out[name] = check_value(name, spec, value)
        else:
            unknown.append(name)
    if unknown:
        extra = f" and '{passthrough}.<option>' pass-through" if passthrough else ""
        raise ConfigError("solver.options",
                          f"unknown {backend} backend options {sorted(map(str, unknown))}; "
                          f"known: {sorted(table)}{extra}")
    return out


#: IPOPT options whose type hcmpc checks before IPOPT sees them (others: number or string)
IPOPT_OPTIONS = {
    "tol": Option("float", "convergence tolerance", positive=True),
    "constr_viol_tol": Option("float", "constraint violation tolerance", positive=True),
    "dual_inf_tol": Option("float", "dual infeasibility tolerance", positive=True),
    "compl_inf_tol": Option("float", "complementarity tolerance", positive=True),
    "acceptable_tol": Option("float", "acceptable-level tolerance", positive=True),
    "acceptable_iter": Option("int", "iterations at the acceptable level before stopping"),
    "max_iter": Option("int", "iteration limit"),
    "max_cpu_time": Option("float", "CPU time limit [s]", positive=True),
    "max_wall_time": Option("float", "wall time limit [s]", positive=True),
    "mu_init": Option("float", "initial barrier parameter", positive=True),
    "print_level": Option("int", "IPOPT's verbosity (0-12)"),
    "warm_start_init_point": Option("str", "warm start", choices=("yes", "no")),
    "warm_start_bound_push": Option("float", "warm-start bound push", positive=True),
    "warm_start_mult_bound_push": Option("float", "warm-start multiplier push", positive=True),
    "linear_solver": Option("str", "sparse linear solver (mumps, ma27, ...)"),
    "hessian_approximation": Option("str", "exact or limited-memory",
                                    choices=("exact", "limited-memory")),
    "sb": Option("str", "suppress the banner", choices=("yes", "no")),
}
#: CasADi nlpsol options (not IPOPT's) the ipopt backends accept at the top level
CASADI_NLP_OPTIONS = {
    "print_time": Option("bool", "print CasADi's timing summary"),
    "expand": Option("bool", "expand the MX graph to SX (faster evaluation)"),
    "jit": Option("bool", "just-in-time compile the NLP functions"),
}
#: fatrop options whose type hcmpc checks (others: number or string)
FATROP_OPTIONS = {
    "tol": Option("float", "convergence tolerance", positive=True),
    "max_iter": Option("int", "iteration limit"),
    "mu_init": Option("float", "initial barrier parameter", positive=True),
    "print_level": Option("int", "verbosity"),
}
