"""Backend options declared as data and checked in one place.

Each backend lists its options as :class:`Option` entries (kind, default,
documentation). :func:`check_options` rejects unknown names and wrong types
with a :class:`~hcmpc.exceptions.ConfigError` naming ``solver.options.<name>``,
instead of letting a backend coerce (``int(2.5)``), iterate (a string where a
tuple of flags is expected) or silently fall back. Pass-through families
(``"ipopt.<name>"``, ``"fatrop.<name>"``) are checked against a table of known
names where there is one, and otherwise must be a number or a string.

Solver options are data too (docs/trust-and-faults.md): only options declared
in a backend's tables, with values their ``safe`` pattern accepts (``flags``:
plain optimisation flags; IPOPT's ``linear_solver``: the bundled ``mumps``),
pass without asking. Anything else (``"ipopt.hsllib"``, ``"ipopt.output_file"``,
``"ipopt.linear_solver" = "ma27"``, ``flags = ["-fplugin=..."]``) can name a
file or a library or redirect output, and is refused with a
:class:`~hcmpc.exceptions.ConfigError` naming it unless the caller allows it
by name (:func:`trusting_solver_options`; the CLI's ``--allow-solver-option``).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from hcmpc.exceptions import ConfigError
from hcmpc.fields import INT_MAX, Spec
from hcmpc.fields import check_value as check_field

#: option kinds and the Python values they accept
KINDS = ("float", "int", "bool", "str", "flags", "dict", "number-or-str")
#: the kinds checked by :func:`hcmpc.fields.check_value` (the settings' own machinery)
_FIELD_KINDS = ("float", "int", "bool", "str")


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
    safe : str, optional
        A regular expression the value (each string of a ``"flags"`` value)
        must match in full to be data; a value it does not match needs the
        caller's explicit allowance (:func:`trusting_solver_options`).
        ``None``: every value of the kind is data.
    ge, le : float, optional
        Range of a number (an ``"int"`` is also at most
        :data:`hcmpc.fields.INT_MAX`: the solvers' C ``int``, no wraparound).
    tolerance : bool
        A stopping tolerance of the solver: ``le`` is the loosest value hcmpc
        passes. A looser one is refused (naming the option), whatever the
        caller allows: hcmpc checks every solution at its own tolerances
        (:mod:`hcmpc.solvers.verify`), which no solver option changes.
    table : mapping of str to Option, optional
        The keys a ``"dict"`` option may hold and their declarations (``None``:
        any; ``init_options`` are checked as the options of their backend).
    """

    kind: str
    doc: str = ""
    positive: bool = False
    choices: tuple[str, ...] = ()
    default: Any = None
    safe: str | None = None
    ge: float | None = None
    le: float | None = None
    tolerance: bool = False
    table: Mapping[str, Option] | None = None

    def __post_init__(self) -> None:
        if self.tolerance and (self.kind != "float" or self.le is None):
            raise ValueError("a tolerance option is a float with a declared bound le=")

    @property
    def spec(self) -> Spec:
        """The option as a :class:`hcmpc.fields.Spec` (its kind, range and choices); an
        integer without a declared minimum is at least ``-INT_MAX``."""
        ge = self.ge
        if ge is None and self.kind == "int" and not self.positive:
            ge = -INT_MAX
        return Spec(help=self.doc or "solver option", kind=self.kind, ge=ge,
                    gt=0.0 if self.positive and ge is None else None, le=self.le,
                    choices=self.choices or None)

    def range_text(self) -> str:
        """The accepted values as the docs show them (``"> 0, <= 1e-06"``, ``"1 .. 100"``)."""
        if self.kind == "int":
            low = self.ge if self.ge is not None else (1 if self.positive else None)
            high = min(INT_MAX, int(self.le)) if self.le is not None else INT_MAX
            return f"{'' if low is None else f'{low:g}'} .. {high}".strip()
        if self.kind == "float":
            parts = [f">= {self.ge:g}" if self.ge is not None else
                     ("> 0" if self.positive else "finite")]
            if self.le is not None:
                parts.append(f"<= {self.le:g}")
            return ", ".join(parts)
        if self.choices:
            return "one of " + ", ".join(self.choices)
        return ""


def _type_error(name: str, expected: str, value: Any) -> ConfigError:
    return ConfigError(f"solver.options.{name}",
                       f"expected {expected}, got {value!r} ({type(value).__name__})")


def _too_loose(name: str, spec: Option, value: float) -> ConfigError:
    return ConfigError(f"solver.options.{name}", (
        f"refused: {value!r} is looser than the loosest value hcmpc passes ({spec.le:g}); "
        "hcmpc accepts a solution by its own checks (feasibility, value) at its own "
        "tolerances, which no solver option changes, so a looser stopping test only gives "
        "solutions that fail them (docs/solvers.md)"))


def check_value(name: str, spec: Option, value: Any) -> Any:
    """``value`` converted to the option's kind, or a :class:`ConfigError`.

    Numbers, booleans and strings are checked by the settings' machinery
    (:func:`hcmpc.fields.check_value`: type, range, choices, integers at most
    :data:`~hcmpc.fields.INT_MAX`); a tolerance beyond its bound is refused.
    """
    kind = spec.kind
    field = f"solver.options.{name}"
    if kind in _FIELD_KINDS:
        if kind == "float" and spec.tolerance and isinstance(value, (int, float)) \
                and not isinstance(value, bool) and value > spec.le:  # type: ignore[operator]
            raise _too_loose(name, spec, value)
        out = check_field(spec.spec, field, value)
        return float(out) if kind == "float" else out
    if kind == "number-or-str":
        if isinstance(value, str):
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _type_error(name, "a number or a string", value)
        if isinstance(value, int):
            return check_field(Spec(help="", kind="int", ge=-INT_MAX), field, value)
        return check_field(Spec(help="", kind="float"), field, value)
    if kind == "flags":
        if isinstance(value, str) or not isinstance(value, (list, tuple)) \
                or not all(isinstance(v, str) for v in value):
            raise _type_error(name, 'a list of strings such as ["-O2"]', value)
        return tuple(value)
    if kind == "dict":
        if not isinstance(value, Mapping):
            raise _type_error(name, "a table (dict)", value)
        if spec.table is None:
            return dict(value)
        unknown = sorted(str(k) for k in value if k not in spec.table)
        if unknown:
            raise ConfigError(f"solver.options.{name}", f"unknown keys {unknown}; known: "
                                                        f"{sorted(spec.table)}")
        return {k: check_value(f"{name}.{k}", spec.table[k], v) for k, v in value.items()}
    raise ValueError(f"unknown option kind {kind!r}")  # pragma: no cover - table error


#: C compiler flags that only tune code generation (no file, plugin, spec or linker input)
SAFE_FLAGS = (r"-O[0-3sgz]?|-g[0-3]?|-w|-DNDEBUG|-(march|mtune)=[A-Za-z0-9_.+-]+"
              r"|-m(no-)?[a-z0-9]+(-[a-z0-9]+)*|-ffp-contract=(off|on|fast)"
              r"|-f(no-)?(fast-math|math-errno|trapping-math|finite-math-only|signed-zeros"
              r"|associative-math|reciprocal-math|unroll-loops|omit-frame-pointer"
              r"|strict-aliasing|tree-vectorize|vectorize|PIC|pic)")
#: the ``flags`` option of the backends that compile C code
COMPILER_FLAGS = Option("flags", "C compiler flags (default ['-O2', '-march=native']); flags "
                        "outside SAFE_FLAGS need --allow-solver-option flags", safe=SAFE_FLAGS)
#: an option name the caller may allow (``ipopt.hsllib``, ``flags``)
_OPTION_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_TRUSTED: contextvars.ContextVar[frozenset[str]] = contextvars.ContextVar(
    "hcmpc_trusted_solver_options", default=frozenset())


def allowed_names(names: Iterable[str]) -> frozenset[str]:
    """``names`` checked as option names (``"ipopt.hsllib"``), as a set.

    Raises
    ------
    ConfigError
        ``names`` is a string, or holds something that is not an option name.
    """
    if isinstance(names, str):
        raise ConfigError("allow_solver_options", "expected a list of option names, not a string")
    out = set()
    for name in names:
        if not isinstance(name, str) or not _OPTION_NAME.match(name):
            raise ConfigError("--allow-solver-option", f"expected an option name such as "
                                                       f"'ipopt.output_file', got {name!r}")
        out.add(name)
    return frozenset(out)


def trusted_solver_options() -> frozenset[str]:
    """The option names allowed beyond the declared data options (in this context)."""
    return _TRUSTED.get()


@contextlib.contextmanager
def trusting_solver_options(names: Iterable[str]) -> Iterator[frozenset[str]]:
    """Allow the options ``names`` (joined with any enclosing allowance) while inside.

    The CLI wraps each command in one built from ``--allow-solver-option``;
    :class:`~hcmpc.controller.HCMPC` enters its ``allow_solver_options`` around
    every solver it builds.
    """
    token = _TRUSTED.set(_TRUSTED.get() | allowed_names(names))
    try:
        yield _TRUSTED.get()
    finally:
        _TRUSTED.reset(token)


def _refuse_unless_trusted(backend: str, name: str, value: Any, spec: Option | None,
                           known: Mapping[str, Option]) -> None:
    """Raise unless option ``name`` with ``value`` is data or allowed by the caller."""
    if spec is not None and spec.safe is None:
        return
    if spec is not None:
        values = value if isinstance(value, tuple) else (value,)
        bad = [v for v in values if not re.fullmatch(spec.safe, str(v))]
        if not bad:
            return
        why = f"the value {bad[0]!r} is not one hcmpc passes as data"
    else:
        why = (f"not one of the {backend} pass-through options hcmpc passes as data "
               f"({', '.join(sorted(known))})")
    short = name.split(".", 1)[1] if "." in name else name
    if {name, short} & trusted_solver_options():
        return
    raise ConfigError(f"solver.options.{name}", (
        f"refused: {why}; solver options are data, and this one could load a library, name a "
        f"file or redirect output. Allow it explicitly with --allow-solver-option {name} "
        f"(Python: allow_solver_options=[{name!r}]); see docs/trust-and-faults.md"))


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
        Unknown name (the message lists the known ones), wrong type, or an
        option that is not data and not allowed (:func:`trusting_solver_options`).
    """
    out: dict[str, Any] = {}
    unknown = []
    for name, value in given.items():
        if name in table:
            out[name] = check_value(name, table[name], value)
            _refuse_unless_trusted(backend, name, out[name], table[name], table)
        elif passthrough and isinstance(name, str) and name.startswith(passthrough + "."):
            key = name.split(".", 1)[1]
            known = (passthrough_table or {}).get(key)
            out[name] = check_value(name, known or Option("number-or-str"), value)
            _refuse_unless_trusted(backend, name, out[name], known, passthrough_table or {})
        else:
            unknown.append(name)
    if unknown:
        extra = f" and '{passthrough}.<option>' pass-through" if passthrough else ""
        raise ConfigError("solver.options",
                          f"unknown {backend} backend options {sorted(map(str, unknown))}; "
                          f"known: {sorted(table)}{extra}")
    return out


def tunes_a_tolerance(options: Mapping[str, Any], table: Mapping[str, Option],
                      passthrough: str | None = None,
                      passthrough_table: Mapping[str, Option] | None = None) -> bool:
    """Whether ``options`` set one of a backend's declared stopping tolerances
    (:attr:`Option.tolerance`; ``"tol"`` and ``"ipopt.tol"`` alike)."""
    prefix = f"{passthrough}." if passthrough else None
    for name in options:
        key = str(name)
        spec = table.get(key)
        if spec is None and prefix:
            spec = (passthrough_table or {}).get(key.removeprefix(prefix))
        if spec is not None and spec.tolerance:
            return True
    return False


#: the loosest solver tolerances hcmpc passes (``Option.le`` of the tolerance options): the
#: solution check's own tolerances (:data:`hcmpc.solvers.verify.LOOSEST`) do not depend on them
LOOSEST_TOL = 1e-6
#: IPOPT's progress output levels (0: nothing; written to stderr, never to stdout)
PRINT_LEVELS = {"ge": 0, "le": 12}


def tol_option(doc: str, le: float = LOOSEST_TOL, **kw: Any) -> Option:
    """A stopping tolerance of a solver, at most ``le`` (see :attr:`Option.tolerance`)."""
    return Option("float", doc, positive=True, le=le, tolerance=True, **kw)


#: IPOPT options whose type hcmpc checks before IPOPT sees them (others are refused)
IPOPT_OPTIONS = {
    "tol": tol_option("convergence tolerance"),
    "constr_viol_tol": tol_option("constraint violation tolerance", 1e-7),
    "dual_inf_tol": tol_option("dual infeasibility tolerance", 1.0),
    "compl_inf_tol": tol_option("complementarity tolerance", 1e-4),
    "acceptable_tol": tol_option("acceptable-level tolerance (an acceptable point is never "
                                 "optimal)", 1.0),
    "acceptable_iter": Option("int", "iterations at the acceptable level before stopping",
                              ge=0),
    "max_iter": Option("int", "iteration limit", ge=0),
    "max_cpu_time": Option("float", "CPU time limit [s]", positive=True),
    "max_wall_time": Option("float", "wall time limit [s]", positive=True),
    "mu_init": Option("float", "initial barrier parameter", positive=True, le=1e6),
    "print_level": Option("int", "IPOPT's verbosity (0-12), written to stderr", **PRINT_LEVELS),
    "warm_start_init_point": Option("str", "warm start", choices=("yes", "no")),
    "warm_start_bound_push": Option("float", "warm-start bound push", positive=True, le=0.5),
    "warm_start_mult_bound_push": Option("float", "warm-start multiplier push", positive=True,
                                         le=0.5),
    "linear_solver": Option("str", "sparse linear solver (mumps; the HSL and Pardiso solvers load "
                            "a library and need --allow-solver-option)", safe="mumps"),
    "hessian_approximation": Option("str", "exact or limited-memory",
                                    choices=("exact", "limited-memory")),
    "sb": Option("str", "suppress the banner", choices=("yes", "no")),
}
#: CasADi nlpsol options (not IPOPT's) the ipopt backends accept at the top level
CASADI_NLP_OPTIONS = {
    "print_time": Option("bool", "print CasADi's timing summary (to stderr)"),
    "expand": Option("bool", "expand the MX graph to SX (faster evaluation)"),
    "jit": Option("bool", "just-in-time compile the NLP functions"),
}
#: fatrop's convergence tolerance unless the user gives one (tighter ones stall: fatrop_.py)
FATROP_TOL = 1e-6
#: fatrop options whose type hcmpc checks (others are refused)
FATROP_OPTIONS = {
    "tol": tol_option("convergence tolerance"),
    "max_iter": Option("int", "iteration limit", positive=True),
    "mu_init": Option("float", "initial barrier parameter", positive=True, le=1e6),
    "print_level": Option("int", "verbosity, written to stderr", **PRINT_LEVELS),
}
