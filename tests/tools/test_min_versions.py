"""tools/min_versions.py: lower bounds read from pyproject.toml, constraints, the test subset.

The install itself (minutes, downloads) is not run here; these tests check what it is given.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("min_versions", ROOT / "tools" / "min_versions.py")
mv = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mv)


def _pyproject(tmp_path: Path, deps: list[str], extras: dict[str, list[str]]) -> Path:
    lines = ["[project]", f"dependencies = {json.dumps(deps)}", "[project.optional-dependencies]"]
    lines += [f"{name} = {json.dumps(reqs)}" for name, reqs in extras.items()]
    path = tmp_path / "pyproject.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_bounds_of_dependencies_and_extra(tmp_path: Path) -> None:
    path = _pyproject(tmp_path, ["numpy>=1.26", "Py_CDD.lib >= 3.0, <4"],
                      {"dev": ["dask[distributed]>=2024.1", "numpy>=1.26"], "docs": ["mk>=1"]})
    assert mv.lower_bounds(path) == {"numpy": "1.26", "py-cdd-lib": "3.0", "dask": "2024.1"}
    assert mv.lower_bounds(path, ()) == {"numpy": "1.26", "py-cdd-lib": "3.0"}
    assert "mk" in mv.lower_bounds(path, ("dev", "docs"))


@pytest.mark.parametrize("deps, extras, message", [
    (["numpy"], {}, "needs exactly one '>=' lower bound"),
    (["numpy<3"], {}, "needs exactly one '>=' lower bound"),
    (["numpy>=1; python_version<'3.12'"], {}, "markers unsupported"),
    (["numpy>=1.26"], {"dev": ["numpy>=2"]}, "numpy: two lower bounds, 1.26 and 2"),
])
def test_bad_requirements_are_refused(tmp_path: Path, deps, extras, message) -> None:
    path = _pyproject(tmp_path, deps, extras or {"dev": []})
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        mv.lower_bounds(path)


def test_unknown_extra_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"no extras \['nope'\]"):
        mv.lower_bounds(_pyproject(tmp_path, ["numpy>=1"], {"dev": []}), ("nope",))


def test_constraints_pin_every_bound_and_pins_override() -> None:
    bounds = {"numpy": "1.26", "daqp": "0.8.1"}
    assert mv.constraints(bounds, []) == "numpy==1.26\ndaqp==0.8.1\n"
    assert mv.constraints(bounds, ["DAQP==0.9.0"]) == "numpy==1.26\ndaqp==0.9.0\n"
    for bad in ("daqp>=0.9", "daqp==", "scipy==1.11"):
        with pytest.raises(ValueError, match="expected NAME==VERSION"):
            mv.constraints(bounds, [bad])


def test_project_bounds_cover_every_requirement() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    bounds = mv.lower_bounds(ROOT / "pyproject.toml")
    names = {mv.lower_bound(r)[0]
             for r in project["dependencies"] + project["optional-dependencies"]["dev"]}
    assert set(bounds) == names and "numpy" in bounds and "pytest" in bounds
    assert mv.main(["--constraints"]) == 0


def test_subset_names_existing_tests() -> None:
    for entry in mv.SUBSET:
        path, _, function = entry.partition("::")
        assert (ROOT / path).is_file(), entry
        if function:
            tree = ast.parse((ROOT / path).read_text())
            assert function in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}, entry
