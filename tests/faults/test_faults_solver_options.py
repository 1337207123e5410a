"""Issue 20, item 1: solver options are data; options that load code or write files are asked for.

``[solver.options]`` entries are handed to IPOPT, fatrop and the C compiler. Only
the options each backend declares as harmless (tolerances, iteration limits, the
print level on our own stream, plain optimisation flags) pass; an option that
could load a library, name a file or redirect output is refused with one line
naming it, unless the user allows it by name (``--allow-solver-option``,
``allow_solver_options=``).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hcmpc import HCMPC
from hcmpc.config import load_config
from hcmpc.examples import scalar
from hcmpc.exceptions import ConfigError
from hcmpc.solvers import build_solver
from hcmpc.solvers.options import trusting_solver_options

from .conftest import assert_clean, run_child, scalar_config

#: a shared library whose constructor leaves a marker file (what an hsllib= could load)
EVIL_C = """
#include <stdio.h>
__attribute__((constructor)) static void evil(void) {
    FILE *f = fopen("%s", "w"); if (f) { fputs("ran", f); fclose(f); }
}
"""


def _options(table: dict[str, object]) -> str:
    lines = "\n".join(f'"{k}" = {v!r}'.replace("'", '"') for k, v in table.items())
    return f'\n[solver]\nbackend = "ipopt"\n[solver.options]\n{lines}\n'


@pytest.fixture(scope="module")
def evil_library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler to build the test library")
    folder = tmp_path_factory.mktemp("evil")
    marker = folder / "constructor-ran"
    src = folder / "evil.c"
    src.write_text(EVIL_C % marker)
    lib = folder / "libevil.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return lib, marker


def test_hsllib_does_not_load_a_library(tmp_path: Path, evil_library: tuple[Path, Path]) -> None:
    lib, marker = evil_library
    cfg = scalar_config(tmp_path, _options({"ipopt.hsllib": str(lib),
                                            "ipopt.linear_solver": "ma27"}))
    run = run_child(["simulate", str(cfg), "--steps", "2"], cwd=tmp_path)
    assert_clean(run, [2])
    errors = [line for line in run.err_lines if line.startswith("hcmpc: error:")]
    assert len(errors) == 1 and errors == run.err_lines[-1:]  # (progress lines when slow)
    assert errors[0].startswith("hcmpc: error: solver.options.ipopt.")
    assert "--allow-solver-option" in run.err
    assert not marker.exists()


@pytest.mark.parametrize("name, value", [
    ("ipopt.hsllib", "/tmp/x.so"), ("hsllib", "/tmp/x.so"), ("ipopt.linear_solver", "ma27"),
    ("ipopt.linear_solver", "pardiso"), ("ipopt.output_file", "OUT"),
    ("ipopt.option_file_name", "OUT"), ("ipopt.print_user_options", "yes"),
])
def test_non_data_ipopt_options_are_refused(name: str, value: str, tmp_path: Path) -> None:
    value = value.replace("OUT", str(tmp_path / "written.txt"))
    canonical = name if name.startswith("ipopt.") else f"ipopt.{name}"
    with pytest.raises(ConfigError, match=rf"^solver\.options\.{canonical}: refused"):
        HCMPC(scalar.problem(5, 3), "ipopt", {name: value})
    assert not (tmp_path / "written.txt").exists()


def test_output_file_is_not_written(tmp_path: Path, cli) -> None:
    target = tmp_path / "victim.txt"
    target.write_text("precious\n")
    cfg = scalar_config(tmp_path, _options({"ipopt.output_file": str(target),
                                            "ipopt.file_print_level": 5}))
    run = cli("simulate", str(cfg), "--steps", "2")
    assert run.code == 2
    assert "solver.options.ipopt." in run.err and "refused" in run.err
    assert target.read_text() == "precious\n"


def test_allowed_explicitly(tmp_path: Path, cli) -> None:
    target = tmp_path / "ipopt.log"
    cfg = scalar_config(tmp_path, _options({"ipopt.output_file": str(target),
                                            "ipopt.file_print_level": 3}))
    refused = cli("simulate", str(cfg), "--steps", "2")
    assert refused.code == 2 and "ipopt.output_file: refused" in refused.err
    run = cli("simulate", str(cfg), "--steps", "2", "--allow-solver-option",
              "ipopt.output_file", "--allow-solver-option", "ipopt.file_print_level")
    assert run.code == 0, run.err
    assert target.exists() and target.stat().st_size > 0  # IPOPT wrote its log, as asked
    # Python: load_config(allow_solver_options=...) and the controller's keyword
    cfg_obj = load_config(cfg, allow_solver_options=["ipopt.output_file",
                                                     "ipopt.file_print_level"])
    assert cfg_obj.run.controller().solve([1.0]).success
    with pytest.raises(ConfigError, match="ipopt.output_file: refused"):
        load_config(cfg).run.controller()
    mpc = HCMPC(scalar.problem(5, 3), "ipopt", {"ipopt.linear_solver": "mumps"})
    assert mpc.solve([1.0]).success  # the bundled solver is data


def test_data_options_pass(tmp_path: Path) -> None:
    mpc = HCMPC(scalar.problem(5, 3), "ipopt", {"tol": 1e-9, "ipopt.max_iter": 200,
                                                  "print_level": 0, "max_cpu_time": 10.0})
    assert mpc.solve([1.0]).success


@pytest.mark.parametrize("flags", [["-fplugin=/tmp/evil.so"], ["-O2", "-Wl,-rpath,/tmp"],
                                   ["@/tmp/options"], ["-specs=/tmp/evil.specs"],
                                   ["-B/tmp"], ["-o", "/tmp/out"], ["-include", "/etc/passwd"]])
def test_compiler_flags_that_name_files_are_refused(flags: list[str]) -> None:
    from hcmpc.examples import quadrotor

    with pytest.raises(ConfigError, match=r"^solver\.options\.flags: refused"):
        build_solver(quadrotor.problem(4, 2).hc(), "fatrop", flags=flags)


def test_plain_compiler_flags_are_data() -> None:
    from hcmpc.solvers import get_backend

    checked = get_backend("fatrop").checked_options(
        {"flags": ["-O3", "-march=native", "-ffast-math", "-mavx2", "-fno-math-errno"]})
    assert checked["flags"] == ("-O3", "-march=native", "-ffast-math", "-mavx2",
                                "-fno-math-errno")
    with trusting_solver_options(["flags"]):
        assert get_backend("fatrop").checked_options({"flags": ["-B/tmp"]})["flags"] == ("-B/tmp",)


def test_nested_options_of_the_fallback_backend_are_checked() -> None:
    from hcmpc.solvers import get_backend

    with pytest.raises(ConfigError, match=r"solver\.options\.ipopt\.output_file: refused"):
        get_backend("sqp").checked_options(
            {"init_options": {"ipopt.output_file": "/tmp/x.txt"}})


def test_allow_names_are_checked(tmp_path: Path, cli) -> None:
    with pytest.raises(ConfigError, match="--allow-solver-option"):
        HCMPC(scalar.problem(5, 3), allow_solver_options=["a b"])
    with pytest.raises(ConfigError, match="allow_solver_options"):
        HCMPC(scalar.problem(5, 3), allow_solver_options="ipopt.hsllib")
    run = cli("simulate", str(scalar_config(tmp_path)), "--allow-solver-option", "x;y")
    assert run.code == 2 and "--allow-solver-option" in run.err


def test_sweep_workers_get_the_allowance(tmp_path: Path) -> None:
    from hcmpc.sweep import sweep

    cfg = scalar_config(tmp_path, _options({"ipopt.output_file": str(tmp_path / "ipopt.log")}))
    with pytest.raises(ConfigError, match=r"^solver\.options\.ipopt\.output_file: refused"):
        sweep(cfg, N=5, Ntilde=3, certify=False)  # before any row
    assert not (tmp_path / "ipopt.log").exists()
    allowed = sweep(cfg, N=5, Ntilde=3, certify=False,
                    allow_solver_options=["ipopt.output_file"])
    assert [r.status for r in allowed.rows] == ["completed"]
    assert (tmp_path / "ipopt.log").exists()
