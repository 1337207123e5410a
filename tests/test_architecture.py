"""The package-level import graph of ``src/hcmpc``, computed from the source.

A node is a top-level module or sub-package of ``hcmpc`` (``controller``,
``config``, ``certificates``); an edge ``a -> b`` is any import of ``b`` in
``a``'s source, imports inside functions included (a lazy import is still a
dependency). ``hcmpc/__init__.py`` is the public facade (it re-exports and is
imported by nobody inside the package) and is not a node.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "hcmpc"


def _node(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "hcmpc" else None


def _top_level() -> set[str]:
    return {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
            if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").exists()}


def _nodes(tree: ast.AST):
    """Every node of ``tree`` but those under ``if TYPE_CHECKING:`` (imports for type checkers
    only, never run)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            yield from (n for child in node.orelse for n in [child, *_nodes(child)])
            continue
        yield node
        yield from _nodes(node)


def imports_of(path: Path) -> set[str]:
    """Every ``hcmpc`` module a file imports (``from hcmpc import x`` counts as ``hcmpc.x``)."""
    out: set[str] = set()
    for node in _nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("hcmpc")}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "hcmpc":
            if node.module == "hcmpc":
                out |= {f"hcmpc.{a.name}" for a in node.names}
            else:
                out.add(node.module)
    return out


def graph() -> dict[str, set[str]]:
    nodes = _top_level()
    edges: dict[str, set[str]] = defaultdict(set)
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE)
        if rel == Path("__init__.py"):
            continue
        source = rel.parts[0].removesuffix(".py")
        for module in imports_of(path):
            target = _node(module)
            if target is None:
                raise AssertionError(f"{rel} imports the hcmpc facade itself ({module})")
            assert target in nodes, f"{rel} imports {module}, which names no hcmpc module"
            if target != source:
                edges[source].add(target)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(set(edges) | {w for ws in edges.values() for w in ws}):
        if v not in index:
            visit(v)
    return found


def test_package_import_graph_has_no_cycle() -> None:
    assert cycles(graph()) == []


def test_config_imports_no_controller() -> None:
    for path in (PACKAGE / "config").rglob("*.py"):
        assert not any(m == "hcmpc.controller" or m.startswith("hcmpc.controller.")
                       for m in imports_of(path)), path


def test_type_checking_imports_are_not_dependencies(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                     "    from hcmpc.problem import X\nelse:\n    import hcmpc.sets\n"
                     "def f():\n    from hcmpc.controller import HCMPC\n")
    assert imports_of(probe) == {"hcmpc.sets", "hcmpc.controller"}


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


#: the floors of the package, lowest first: a module imports only from its own floor (without
#: a cycle, above) or from lower ones
FLOORS = (
    ("_version", "exceptions", "_io", "_json", "_display", "_validate", "interrupts", "limits",
     "progress", "solution", "backends", "cache", "fields", "models", "trajectory"),
    ("compilation", "settings", "execution", "sets"),
    ("problem", "checks", "examples", "transcription", "plant"),
    ("solvers", "controller", "closed_loop", "runspec", "tracking"),
    ("certificates", "config", "export"),
    ("bench", "plots", "reproduce", "sweep"),
    ("cli",),
)


def test_every_module_has_a_floor_and_imports_go_down() -> None:
    floor = {name: i for i, names in enumerate(FLOORS) for name in names}
    assert set(floor) == _top_level(), set(floor) ^ _top_level()
    upward = sorted(f"{a} -> {b}" for a, targets in graph().items() for b in targets
                    if floor[b] > floor[a])
    assert upward == []
