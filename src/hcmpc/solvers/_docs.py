"""The solver-options reference, generated from the backends' declarations (docs/solvers.md).

``<!-- hcmpc:solver-options -->`` in a docs page becomes, for every registered
backend, one table of its options (kind, accepted range, default, what it does)
and the tolerances of hcmpc's own solution check for that backend, all read from
the :class:`~hcmpc.solvers.options.Option` tables and solver classes, so the page
cannot drift from the code.
"""

from __future__ import annotations

import importlib
import inspect

from dataclasses import fields

from hcmpc.backends import Capabilities, backend_names, capabilities, get_backend
from hcmpc.fields import show
from hcmpc.solvers.options import Option

#: the marker the docs hook replaces
MARK = "<!-- hcmpc:solver-options -->"


def _row(name: str, opt: Option) -> str:
    accepted = opt.range_text() or ("a list of strings" if opt.kind == "flags" else "")
    if opt.tolerance:
        accepted += " (looser: refused)"
    default = "" if opt.default is None else show(opt.default)
    return f"| `{name}` | {opt.kind} | {accepted} | {default} | {opt.doc} |"


def _check_tolerances(name: str) -> str:
    backend = get_backend(name)
    cls_name = str(inspect.signature(type(backend).build).return_annotation)
    cls = getattr(importlib.import_module(type(backend).__module__), cls_name, None)
    tol = getattr(cls, "tolerances", None)
    if tol is None:
        return ""
    text = (f"hcmpc's check of its solutions: dynamics residual <= {tol.dynamics:g}, "
            f"constraint violation <= {tol.constraints:g} (relative), value <= {tol.value:g}.")
    if backend.approximate:
        text += " Its iterates are approximate: no certificate uses them."
    return text


#: the capabilities the table shows (yes/no columns), in order
_SHOWN = ("converged", "linear_only", "soft_sets", "compiles", "initial_guess")


def capabilities_table() -> str:
    """One row per backend, one yes/no column per declared :class:`Capabilities` field."""
    names = [f.name for f in fields(Capabilities) if f.name in _SHOWN]
    head = "| backend | " + " | ".join(f"`{n}`" for n in names) + " |"
    rows = [head, "|---" * (len(names) + 1) + "|"]
    for name in backend_names():
        caps = capabilities(name)
        rows.append(f"| `{name}` | " + " | ".join("yes" if getattr(caps, n) else "no"
                                                  for n in names) + " |")
    legend = ("What each column means: the attributes of `hcmpc.backends.Capabilities` (the "
              "declarations this table is read from). `soft_sets`: solves problems with soft "
              "sets ([Soft constraints](soft-constraints.md)); the others refuse them.")
    return "\n".join(["### Capabilities", "", *rows, "", legend, ""])


def render_markdown() -> str:
    """The capabilities table and every backend's option table (docs/solvers.md)."""
    out = [capabilities_table()]
    for name in backend_names():
        backend = get_backend(name)
        out += [f"### {name}", "", _check_tolerances(name), ""]
        rows = [(k, o) for k, o in backend.options.items()]
        rows += [(f"{k}.{key}", opt) for k, o in backend.options.items() if o.table
                 for key, opt in o.table.items()]
        if backend.passthrough:
            rows += [(f"{backend.passthrough}.{k}", o) for k, o in
                     backend.passthrough_options.items()]
        if not rows:
            out += ["No options.", ""]
            continue
        out += ["| option | kind | accepted | default | what it does |",
                "|---|---|---|---|---|", *(_row(k, o) for k, o in rows), ""]
    return "\n".join(out)
