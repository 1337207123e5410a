"""No function over :data:`MAX_FUNCTION` lines and no module over :data:`MAX_MODULE` lines.

A function's length is ``end_lineno - lineno + 1`` of its ``def`` (docstring included; a
decorator is not counted). The check covers the modules matched by :data:`CHECKED` (globs
relative to ``src/hcmpc``) less :data:`EXCLUDED`; widen it by editing the two lists.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hcmpc

PACKAGE = Path(hcmpc.__file__).parent
MAX_FUNCTION = 80
MAX_MODULE = 400

#: globs, relative to src/hcmpc, of the modules checked
CHECKED = ("**/*.py",)
#: globs, relative to src/hcmpc, left out of CHECKED
EXCLUDED = ("reproduce/**/*.py",)


def checked_modules() -> list[Path]:
    found = {p for pattern in CHECKED for p in PACKAGE.glob(pattern)}
    left_out = {p for pattern in EXCLUDED for p in PACKAGE.glob(pattern)}
    return sorted(found - left_out)


def test_the_globs_match_modules():
    assert checked_modules(), f"no module of {PACKAGE} matches {CHECKED}"
    assert all(p.suffix == ".py" for p in checked_modules())


@pytest.mark.parametrize("path", checked_modules(),
                         ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_module_and_function_sizes(path):
    source = path.read_text(encoding="utf-8")
    lines = len(source.splitlines())
    assert lines <= MAX_MODULE, f"{path.name} has {lines} lines (at most {MAX_MODULE})"
    long = [f"{node.name} (line {node.lineno}): {node.end_lineno - node.lineno + 1} lines"
            for node in ast.walk(ast.parse(source))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION]
    assert not long, f"functions over {MAX_FUNCTION} lines in {path.name}: " + "; ".join(long)
