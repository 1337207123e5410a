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

from hcmpc.backends import backend_names, get_backend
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


def render_markdown() -> str:
    """Every backend's option table (the reference of docs/solvers.md)."""
    out = []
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
