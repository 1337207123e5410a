"""The opt-in ``export-c`` backend: the exported library behind the Python controller."""

from __future__ import annotations

import numpy as np
import pytest

from hcmpc import HCMPC, simulate
from hcmpc.compilation import find_compiler
from hcmpc.examples import double_integrator, scalar
from hcmpc.exceptions import InfeasibleError
from hcmpc.solution import Status
from hcmpc.solvers import build_solver, get_backend

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def test_closed_loop_equals_daqp():
    fam = double_integrator.problem(20, 10)
    ours = simulate(HCMPC(fam, backend="export-c"), double_integrator.X0, 80)
    ref = simulate(HCMPC(fam), double_integrator.X0, 80)
    assert ours.success and ours.steps == ref.steps
    np.testing.assert_allclose(ours.inputs, ref.inputs, atol=1e-10)
    assert ours.closed_loop_cost == pytest.approx(ref.closed_loop_cost, rel=1e-11)


def test_infeasible_state_is_confirmed_and_raised():
    solver = build_solver(scalar.problem(5, 3).hc(), "export-c")
    sol = solver.solve([40.0], check=False)
    assert sol.status is Status.INFEASIBLE and "first infeasible predicted state" in sol.message
    with pytest.raises(InfeasibleError):
        solver.solve([40.0])


def test_library_is_cached_by_content():
    problem = scalar.problem(5, 3).hc()
    first = build_solver(problem, "export-c").library.path
    assert build_solver(problem, "export-c").library.path == first
    assert build_solver(scalar.problem(6, 3).hc(), "export-c").library.path != first


def test_nonlinear_problem_is_not_supported():
    from hcmpc.examples import quadrotor

    assert "linear-quadratic" in get_backend("export-c").supports(quadrotor.problem(4, 2).hc())


# -- the cached library is loaded only after the kernel cache's checks (issue 30, item 7) ------

SOLVE = """
import sys
from hcmpc.examples import scalar
from hcmpc.solvers import build_solver
solver = build_solver(scalar.problem(5, 3).hc(), "export-c")
assert solver.solve([4.0]).success
print(solver.library.path)
"""


def _run(cache, tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "HCMPC_CACHE_DIR": str(cache),
           "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    proc = subprocess.run([sys.executable, "-c", SOLVE], env=env, capture_output=True,
                          text=True, timeout=300, check=False, cwd=tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])  # SIGBUS: -7
    return Path(proc.stdout.strip().splitlines()[-1])


def _planted(tmp_path, marker):
    import subprocess

    source = tmp_path / "evil.c"
    source.write_text("#include <stdlib.h>\n__attribute__((constructor)) static void evil(void)"
                      f' {{ system("touch {marker}"); }}\nint hcmpc_solve_z(void) {{ return 0; }}\n'
                      "int hcmpc_step(void) { return 0; }\n")
    lib = tmp_path / "evil.so"
    subprocess.run([find_compiler(), "-shared", "-fPIC", "-o", str(lib), str(source)],
                   check=True, capture_output=True)
    return lib


@pytest.mark.parametrize("tamper", ["truncated", "planted", "mode 666", "symlink"])
def test_a_tampered_cached_library_is_rebuilt_never_loaded(tmp_path, tamper):
    import os
    import shutil

    from hcmpc.cache import check_library, file_sha256

    cache = tmp_path / "cache"
    path = _run(cache, tmp_path)
    good = path.read_bytes()
    marker = tmp_path / "MARKER"
    if tamper == "truncated":  # a new, shorter file (truncating in place would hit a mapping)
        half = tmp_path / "half.so"
        half.write_bytes(good[: len(good) // 2])
        os.chmod(half, 0o600)
        os.replace(half, path)
    elif tamper == "planted":
        shutil.copy(_planted(tmp_path, marker), path)
        os.chmod(path, 0o600)
    elif tamper == "mode 666":
        os.chmod(path, 0o666)
    else:
        path.unlink()
        path.symlink_to(_planted(tmp_path, marker))
    assert _run(cache, tmp_path) == path
    assert not marker.exists()
    assert not path.is_symlink() and (os.stat(path).st_mode & 0o077) == 0
    key = path.stem.rsplit("_", 1)[1]
    assert check_library(path, key)[0] is None and file_sha256(path) == file_sha256(path)
    assert len(path.read_bytes()) == len(good)
