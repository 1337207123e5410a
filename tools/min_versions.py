#!/usr/bin/env python3
"""Install the lowest versions ``pyproject.toml`` allows and run a fast subset of the tests.

The lower bounds are read from ``pyproject.toml`` (``[project] dependencies`` and the extras
named by ``--extras``, ``dev`` by default): every ``NAME>=X`` becomes the constraint
``NAME==X``, ``pip install -e ".[dev]"`` runs under those constraints in a fresh virtual
environment (binary wheels only, except :data:`SOURCE_ONLY`), ``pip freeze`` shows what was
installed, and pytest runs :data:`SUBSET` (or the arguments given after ``--``) in the
repository root. A bound that fails here is raised in ``pyproject.toml`` to the lowest
release that passes (``--pin`` tries one), never lowered untested.

Run (5 to 6 minutes on a busy 2-core machine: 4 to 4.5 for downloads and the install, 70 to
100 s for the tests)::

    python tools/min_versions.py                  # fresh venv in /tmp/hcmpc-min-venv
    python tools/min_versions.py --venv DIR       # another folder (it is cleared)
    python tools/min_versions.py --pin daqp==0.9.0  # try one version instead of the bound
    python tools/min_versions.py --constraints    # print the constraints and stop
    python tools/min_versions.py -- tests/test_problem.py   # other tests

The exit status is pytest's (or pip's, when the install fails).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_VENV = Path(tempfile.gettempdir()) / "hcmpc-min-venv"
FAST = "tests/solvers/test_fast_backends.py::test_"
# Fast subset (70-100 s on a busy 2-core machine): problem and config validation, the QP/NLP backends
# (fatrop, rti on HPIPM and daqp-fast among them), the paper's scalar certificates, the CLI's
# closed loop, python-control/pandas interop, dask.
SUBSET = (
    "tests/test_problem.py",
    "tests/test_config.py",
    "tests/solvers/test_backends.py",
    f"{FAST}registered",
    f"{FAST}fatrop_matches_qp_solution_on_the_double_integrator",
    f"{FAST}rti_is_exact_on_a_linear_quadratic_problem",
    f"{FAST}daqp_fast_equals_daqp_in_closed_loop",
    "tests/certificates/test_scalar_paper.py",
    "tests/cli/test_cli_simulate.py",
    "tests/models/test_interop.py",
    "tests/sweep/test_sweep_dask.py",
)
# Published as a source distribution only: built here (needs a C compiler); all else is wheels.
SOURCE_ONLY = ("pycddlib-standalone",)
REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[[^\]]*\])?\s*([^;]*)$")


def canonical(name: str) -> str:
    """Normalised project name (PEP 503): ``Pycddlib_Standalone`` -> ``pycddlib-standalone``."""
    return re.sub(r"[-_.]+", "-", name).lower()


def lower_bound(requirement: str) -> tuple[str, str]:
    """``(name, lowest version)`` of a requirement ``NAME[extras]>=X[,...]``.

    Parameters
    ----------
    requirement : str
        One entry of ``pyproject.toml``'s dependency lists.

    Returns
    -------
    tuple of str
        The canonical name and the version after ``>=``.

    Raises
    ------
    ValueError
        When the requirement has an environment marker or no ``>=`` bound (a dependency
        without a tested lower bound is what this tool exists to prevent).
    """
    m = REQUIREMENT.match(requirement)
    if m is None:
        raise ValueError(f"{requirement!r}: not NAME[extras]>=VERSION (markers unsupported)")
    bounds = [s.strip()[2:].strip() for s in m.group(2).split(",") if s.strip().startswith(">=")]
    if len(bounds) != 1:
        raise ValueError(f"{requirement!r}: needs exactly one '>=' lower bound")
    return canonical(m.group(1)), bounds[0]


def lower_bounds(pyproject: Path, extras: tuple[str, ...] = ("dev",)) -> dict[str, str]:
    """Lowest allowed version of every dependency of the project and of ``extras``.

    Parameters
    ----------
    pyproject : Path
        The ``pyproject.toml`` to read.
    extras : tuple of str
        Names in ``[project.optional-dependencies]`` whose requirements are included.

    Returns
    -------
    dict
        Canonical name -> version, in the order of first mention.

    Raises
    ------
    ValueError
        For an unknown extra, a requirement without one ``>=`` bound, or a name given two
        different lower bounds.
    """
    project = tomllib.loads(pyproject.read_text())["project"]
    optional = project.get("optional-dependencies", {})
    unknown = [e for e in extras if e not in optional]
    if unknown:
        raise ValueError(f"no extras {unknown} in {pyproject}")
    found: dict[str, str] = {}
    for requirement in [*project["dependencies"], *(r for e in extras for r in optional[e])]:
        name, version = lower_bound(requirement)
        if found.setdefault(name, version) != version:
            raise ValueError(f"{name}: two lower bounds, {found[name]} and {version}")
    return found


def constraints(bounds: dict[str, str], pins: list[str]) -> str:
    """Text of a pip constraints file pinning each name to its bound (``pins`` override).

    Parameters
    ----------
    bounds : dict
        Canonical name -> version, from :func:`lower_bounds`.
    pins : list of str
        ``NAME==VERSION`` entries that replace the bound of ``NAME`` (for bisecting).

    Returns
    -------
    str
        One ``NAME==VERSION`` line each, bounds first.

    Raises
    ------
    ValueError
        For a pin that is not ``NAME==VERSION`` or names no dependency.
    """
    pinned = dict(bounds)
    for pin in pins:
        name, sep, version = pin.partition("==")
        if not sep or not version or canonical(name) not in bounds:
            raise ValueError(f"--pin {pin!r}: expected NAME==VERSION for one of {list(bounds)}")
        pinned[canonical(name)] = version
    return "".join(f"{name}=={version}\n" for name, version in pinned.items())


def _run(argv: list[str], **kwargs) -> int:
    print("+", " ".join(map(str, argv)), flush=True)
    return subprocess.run(argv, check=False, **kwargs).returncode


def install(venv: Path, python: str, constraint_file: Path, extras: tuple[str, ...]) -> int:
    """Create ``venv`` afresh and install this checkout with ``extras`` under the constraints.

    Returns
    -------
    int
        pip's exit status (0 on success).
    """
    rc = _run([python, "-m", "venv", "--clear", str(venv)])
    if rc:
        return rc
    pip = [str(venv / "bin" / "python"), "-m", "pip"]
    target = f"{ROOT}[{','.join(extras)}]" if extras else str(ROOT)
    return _run([*pip, "install", "--only-binary=:all:", f"--no-binary={','.join(SOURCE_ONLY)}",
                 "-c", str(constraint_file), "-e", target])


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV,
                        help=f"virtual environment to create (cleared first; {DEFAULT_VENV})")
    parser.add_argument("--python", default=sys.executable,
                        help="interpreter the venv is made from (this one by default)")
    parser.add_argument("--extras", default="dev", help="comma-separated extras (dev)")
    parser.add_argument("--pin", action="append", default=[], metavar="NAME==VERSION",
                        help="use VERSION instead of NAME's lower bound (repeatable)")
    parser.add_argument("--constraints", action="store_true",
                        help="print the constraints file and stop")
    parser.add_argument("tests", nargs="*", help=f"pytest arguments (default: {' '.join(SUBSET)})")
    args = parser.parse_args(argv)
    extras = tuple(e for e in args.extras.split(",") if e)
    try:
        text = constraints(lower_bounds(ROOT / "pyproject.toml", extras), args.pin)
    except ValueError as exc:
        print(f"min_versions: {exc}", file=sys.stderr)
        return 2
    if args.constraints:
        print(text, end="")
        return 0
    venv = args.venv.resolve()
    constraint_file = Path(tempfile.mkdtemp(prefix="hcmpc-min-")) / "constraints.txt"
    constraint_file.write_text(text)
    print(f"constraints ({constraint_file}):\n{text}", flush=True)
    start = time.monotonic()
    rc = install(venv, args.python, constraint_file, extras)
    installed = time.monotonic()
    if rc:
        print(f"min_versions: install failed (exit {rc}) after {installed - start:.0f} s")
        return rc
    python = str(venv / "bin" / "python")
    print("pip freeze:", flush=True)
    _run([python, "-m", "pip", "freeze", "--exclude-editable"])
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["HCMPC_CACHE_DIR"] = str(constraint_file.parent / "cache")
    rc = _run([python, "-m", "pytest", "-rfEs", *(args.tests or SUBSET)], cwd=ROOT, env=env)
    done = time.monotonic()
    print(f"min_versions: install {installed - start:.0f} s, tests {done - installed:.0f} s, "
          f"pytest exit {rc}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
