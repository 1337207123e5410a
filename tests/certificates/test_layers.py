"""The certificates' sub-packages import only from their own or lower layers.

Computed from the source: every import (module level or inside a function) of every
module under ``hcmpc/certificates/<layer>/`` names a module of the same or a lower layer
of :data:`LAYERS`, or a module outside :mod:`hcmpc.certificates`.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hcmpc.certificates

PACKAGE = "hcmpc.certificates"
ROOT = Path(hcmpc.certificates.__file__).parent

#: the layers, lowest first
LAYERS = ("formulas", "bounds", "evidence", "report")

#: top-level modules on their way out of the package: any layer may import them
TRANSITIONAL: tuple[str, ...] = ()


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every absolute ``hcmpc`` import in ``path``, nested ones included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: relative import"
            found.append((node.lineno, node.module or ""))
            # ``from hcmpc.certificates.report import theorems`` imports a module too
            found += [(node.lineno, f"{node.module}.{alias.name}") for alias in node.names
                      if (ROOT.parent.parent / f"{node.module}.{alias.name}".replace(".", "/")
                          ).with_suffix(".py").exists()]
    return [(line, mod) for line, mod in found if mod == "hcmpc" or mod.startswith("hcmpc.")]


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of a module of the package; None for a transitional or outside one.

    The package itself and its other top-level modules (:func:`~hcmpc.certificates.certify`)
    sit above every layer.
    """
    if module != PACKAGE and not module.startswith(PACKAGE + "."):
        return None
    parts = module.split(".")[2:]
    if parts and parts[0] in TRANSITIONAL:
        return None
    if parts and parts[0] in LAYERS:
        return LAYERS.index(parts[0])
    return len(LAYERS)


def test_every_module_sits_in_a_layer():
    """Only the entry point, the package and the transitional modules live at the top."""
    top = {p.stem for p in ROOT.glob("*.py")}
    assert top == {"__init__", "certify", *TRANSITIONAL}
    assert {p.name for p in ROOT.iterdir() if p.is_dir() and p.name != "__pycache__"} == set(LAYERS)


@pytest.mark.parametrize("layer", LAYERS)
def test_imports_go_down(layer):
    own = LAYERS.index(layer)
    upward = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        for line, module in imported_modules(path):
            target = layer_of(module)
            if target is not None and target > own:
                upward.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


def test_the_check_sees_nested_and_package_imports(tmp_path):
    """A function-level import and ``from package import module`` are both seen."""
    source = tmp_path / "probe.py"
    source.write_text("def f():\n    from hcmpc.certificates.report import theorems\n")
    modules = [m for _, m in imported_modules(source)]
    assert "hcmpc.certificates.report.theorems" in modules
    assert layer_of("hcmpc.certificates.report.theorems") == LAYERS.index("report")
    assert layer_of("hcmpc.certificates") == len(LAYERS)
