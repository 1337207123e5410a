"""The documented rows of a settings class: key, flag, type, default and meaning.

Read by the TOML schema (:mod:`hcmpc.config.schema`, which checks keys) and the
configuration reference (:mod:`hcmpc.config.reference`), from the field
declarations (:mod:`hcmpc.fields`) and the class's numpydoc ``Attributes``.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

from hcmpc.fields import KINDS, Settings, show

def attributes(doc: str) -> dict[str, tuple[str, str]]:
    """``name -> (type, description)`` from a numpydoc ``Attributes`` section."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, tuple[str, str]] = {}
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes") + 2
    except StopIteration:
        return out
    names: list[str] = []
    kind = ""
    body: list[str] = []
    for line in [*lines[start:], ""]:
        if line and not line.startswith(" "):
            if re.fullmatch(r"-{3,}", line.strip()):  # the next section began
                break
            for name in names:
                out[name] = (kind, " ".join(body))
            head, _, kind = line.partition(" : ")
            names, body = [n.strip() for n in head.split(",")], []
        elif line.strip():
            body.append(line.strip())
    for name in names:
        out[name] = (kind, " ".join(body))
    return out


def settings_rows(cls: type[Settings]) -> list[tuple[str, str, str, str, str]]:
    """``(key, flag, type, default, meaning)`` of every TOML field of a settings class.

    The meaning is the class's numpydoc ``Attributes`` entry (else the field's help);
    the type is the documented one where the docstring gives it.
    """
    docs = attributes(cls.__doc__ or "")
    rows = []
    for field in cls.declared():
        if not field.spec.toml:
            continue
        kind, text = docs.get(field.name, ("", ""))
        rows.append((field.name, field.flag or "", kind or KINDS[field.spec.kind],
                     show(field.default, field.spec.unset, toml=True), text or field.spec.help))
    return rows
