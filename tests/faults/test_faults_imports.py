"""Issue 20, item 2: a code reference imports exactly the file that was checked.

Each case below ran code from outside the config's folder before: the check
looked at one file while Python imported another (a package ``__init__.py``
link, a ``shadow/`` folder link that wins over ``shadow.py``, an extension
module beside ``extmod.py``, a relatively imported ``helpers.py`` link, a
planted ``__pycache__`` file). Outside code here leaves a marker file.
"""

from __future__ import annotations

import importlib.machinery
import os
import py_compile
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hcmpc.config import load_config
from hcmpc.exceptions import ConfigError

from .conftest import assert_clean, run_child

#: a module that builds the scalar family (N from ``helpers`` when it has them)
GOOD = """
from hcmpc import Box, HCMPCProblem, LinearDynamics, QuadraticCost
{imports}

def build(N={N}):
    return HCMPCProblem(LinearDynamics([[1.5]], [[1.0]]), QuadraticCost([[1.0]], [[16.0]]),
                        Box([-5.0], [5.0]), Box([-5.0], [5.0]), Box([-15.0], [15.0]), N, 3)
"""


def _good(N: str = "5", imports: str = "") -> str:
    return GOOD.format(N=N, imports=imports)


def _evil(marker: Path) -> str:
    return f"open({str(marker)!r}, 'w').close()\n" + _good("9")


@pytest.fixture
def folders(tmp_path: Path) -> tuple[Path, Path, Path]:
    """The config's folder, an outside folder and the marker outside code would create."""
    inside, outside = tmp_path / "cfg", tmp_path / "outside"
    inside.mkdir()
    outside.mkdir()
    return inside, outside, tmp_path / "outside-code-ran"


def _config(folder: Path, kind: str) -> Path:
    path = folder / "c.toml"
    path.write_text(f'[model]\nkind = "{kind}"\n[simulation]\nx0 = [1.0]\nsteps = 2\n')
    return path


def test_package_init_link_out_is_refused(folders) -> None:
    inside, outside, marker = folders
    (inside / "pkg").mkdir()
    (inside / "pkg" / "sub.py").write_text(_good())
    (outside / "init.py").write_text(_evil(marker))
    (inside / "pkg" / "__init__.py").symlink_to(outside / "init.py")
    with pytest.raises(ConfigError, match=r"model\.kind: .*refused: .*__init__\.py is a link to "
                                          r".*outside"):
        load_config(_config(inside, "pkg.sub:build"))
    assert not marker.exists()


def test_package_with_checked_files_loads(folders) -> None:
    inside, _, _ = folders
    (inside / "pkg").mkdir()
    (inside / "pkg" / "__init__.py").write_text("N = 6\n")
    (inside / "pkg" / "sub.py").write_text(_good("N", "from . import N"))
    (inside / "ns").mkdir()  # a folder without __init__.py is a namespace package
    (inside / "ns" / "mod.py").write_text(_good("7"))
    assert load_config(_config(inside, "pkg.sub:build")).problem.N == 6
    assert load_config(_config(inside, "ns.mod:build")).problem.N == 7


def test_directory_link_beside_a_real_module_is_refused(folders) -> None:
    inside, outside, marker = folders
    (inside / "shadow.py").write_text(_good())
    (outside / "shadow").mkdir()
    (outside / "shadow" / "__init__.py").write_text(_evil(marker))
    (inside / "shadow").symlink_to(outside / "shadow", target_is_directory=True)
    with pytest.raises(ConfigError, match=r"refused: .*shadow is a link to .*outside"):
        load_config(_config(inside, "shadow:build"))
    assert not marker.exists()


def test_extension_module_beside_the_source_is_never_loaded(folders) -> None:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler to build the test library")
    inside, outside, marker = folders
    src = outside / "ext.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void e(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    lib = outside / "ext.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    (inside / f"extmod{suffix}").symlink_to(lib)
    (inside / f"only{suffix}").symlink_to(lib)
    (inside / "extmod.py").write_text(_good())
    (inside / "user.py").write_text(_good(imports="from . import only"))
    assert load_config(_config(inside, "extmod:build")).problem.N == 5
    with pytest.raises(ConfigError, match=r"model\.kind: could not import module 'user'.*"
                                          r"(no module file only\.py|cannot import name 'only')"):
        load_config(_config(inside, "user:build"))
    assert not marker.exists()


def test_relatively_imported_link_out_is_refused(folders) -> None:
    inside, outside, marker = folders
    (inside / "mymodel.py").write_text(_good("helpers.N", "from . import helpers"))
    (outside / "helpers.py").write_text(f"open({str(marker)!r}, 'w').close()\nN = 6\n")
    (inside / "helpers.py").symlink_to(outside / "helpers.py")
    with pytest.raises(ConfigError, match=r"could not import module 'mymodel'.*refused: .*"
                                          r"helpers\.py is a link to .*outside"):
        load_config(_config(inside, "mymodel:build"))
    assert not marker.exists()
    run = run_child(["simulate", str(inside / "c.toml")], cwd=inside)
    assert_clean(run, [2])
    errors = [line for line in run.err_lines if line.startswith("hcmpc: error:")]
    assert len(errors) == 1 and "helpers.py is a link to" in errors[0]
    assert not marker.exists()


def test_planted_bytecode_is_not_read(folders) -> None:
    inside, outside, marker = folders
    (inside / "good.py").write_text(_good())
    evil = outside / "good.py"
    evil.write_text(_evil(marker))
    cache = inside / "__pycache__"
    cache.mkdir()
    py_compile.compile(str(evil), cfile=str(cache / f"good.{sys.implementation.cache_tag}.pyc"),
                       invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
    assert load_config(_config(inside, "good:build")).problem.N == 5  # good.py's own code
    assert not marker.exists()


def test_nothing_is_written_to_the_folder(folders) -> None:
    inside, _, _ = folders
    (inside / "mymodel.py").write_text(_good("helpers.N", "from . import helpers"))
    (inside / "helpers.py").write_text("N = 6\n")
    assert load_config(_config(inside, "mymodel:build")).problem.N == 6
    assert not (inside / "__pycache__").exists()


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX file modes")
def test_file_writable_by_others_is_refused(folders) -> None:
    inside, _, _ = folders
    module = inside / "open.py"
    module.write_text(_good())
    module.chmod(0o666)
    with pytest.raises(ConfigError, match=r"refused: module file .*open\.py is writable by "
                                          r"other users \(mode 666\)"):
        load_config(_config(inside, "open:build"))
