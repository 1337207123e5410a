"""Run the code blocks of a Markdown page the way a reader would, in order, in one folder.

Block kinds, by the fence's info string:

``python``
    Executed in one namespace per page. A block whose first line is
    ``# file: NAME`` is written to ``NAME`` instead (a module a config names,
    a script the page runs later).
``toml``
    With ``# file: NAME`` first: written to ``NAME`` and loaded with
    :func:`hcmpc.config.load_config` (module files beside it may be used).
    Otherwise parsed with :func:`hcmpc.config.parse_config` (``base_dir`` the
    page's folder). A first line ``# fragment of NAME`` merges the block into
    the built-in config ``NAME`` first (a block showing one table).
``console``
    Lines ``$ hcmpc ...`` run through :func:`hcmpc.cli.main.main`, ``$ python
    ...`` as a child process; each must exit 0 unless the line ends with
    ``# exit N``. Other lines are the output shown to the reader (not checked).
``bash``
    Run with ``bash -euo pipefail`` in the folder (the ``hcmpc`` of this
    environment first on ``PATH``). A line ``pip install ... && CMD`` is a
    setup command: the extras it names must exist in ``pyproject.toml``, and
    ``CMD`` runs as above (``python -m pytest`` is not rerun inside the tests:
    it must be the command CI runs, ``.ci/run``; ``mkdocs build --strict`` is
    the docs build test).
``text`` (and no language)
    Not code: diagrams and output.

The folder starts with a copy of the repository's ``examples/``, so pages
use the paths a reader of a clone has; ``HCMPC_CACHE_DIR`` is private to it.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```", re.DOTALL | re.MULTILINE)
FILE = re.compile(r"^#\s*file:\s*(\S+)\s*$")
FRAGMENT = re.compile(r"^#\s*fragment of\s+(\S+)\s*$")
EXIT = re.compile(r"\s+#\s*exit\s+(\d+)\s*$")
KINDS = ("python", "toml", "console", "bash", "text", "")


@dataclass
class Block:
    kind: str
    code: str
    line: int

    @property
    def first(self) -> str:
        return self.code.splitlines()[0] if self.code.strip() else ""


@dataclass
class Command:
    """One command a page ran, with what it printed."""

    argv: list[str]
    code: int
    out: str
    err: str


@dataclass
class PageRun:
    page: Path
    folder: Path
    namespace: dict[str, Any] = field(default_factory=dict)
    commands: list[Command] = field(default_factory=list)
    configs: list[Any] = field(default_factory=list)
    bash: list[subprocess.CompletedProcess[str]] = field(default_factory=list)


def blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        out.append(Block(m.group(1), m.group(2), text[: m.start()].count("\n") + 1))
    return out


def _env(folder: Path) -> dict[str, str]:
    env = dict(os.environ, HCMPC_CACHE_DIR=str(folder / ".cache"))
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("PYTHONWARNINGS", None)
    return env


def _where(run: PageRun, block: Block) -> str:
    return f"{run.page.name}:{block.line}"


def _python(run: PageRun, block: Block) -> None:
    m = FILE.match(block.first)
    if m:
        (run.folder / m.group(1)).parent.mkdir(parents=True, exist_ok=True)
        (run.folder / m.group(1)).write_text(block.code, encoding="utf-8")
        return
    exec(compile(block.code, _where(run, block), "exec"), run.namespace)  # noqa: S102


def _toml(run: PageRun, block: Block) -> None:
    from hcmpc.config import load_config, parse_config
    from hcmpc.config._loader import builtin_configs

    m = FILE.match(block.first)
    if m:
        path = run.folder / m.group(1)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(block.code, encoding="utf-8")
        run.configs.append(load_config(path))
        return
    data = tomllib.loads(block.code)
    frag = FRAGMENT.match(block.first)
    if frag:
        base = tomllib.loads(builtin_configs()[frag.group(1).replace("-", "_")].read_text())
        for table, values in data.items():
            if isinstance(values, dict) and isinstance(base.get(table), dict):
                base[table] = {**base[table], **values}
            else:
                base[table] = values
        data = base
    run.configs.append(parse_config(data, base_dir=run.folder))


def _hcmpc(run: PageRun, argv: list[str], expected: int, where: str) -> None:
    from hcmpc.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:  # --help, --version: argparse exits
            code = stop.code if isinstance(stop.code, int) else 1
    run.commands.append(Command(argv, code, out.getvalue(), err.getvalue()))
    assert code == expected, (f"{where}: hcmpc {shlex.join(argv)} exited {code}, expected "
                              f"{expected}\n{err.getvalue()}")
    assert "Traceback" not in err.getvalue(), err.getvalue()


def _python_cmd(run: PageRun, argv: list[str], expected: int, where: str) -> None:
    proc = subprocess.run([sys.executable, *argv[1:]], cwd=run.folder, env=_env(run.folder),
                          capture_output=True, text=True, timeout=600, check=False)
    run.commands.append(Command(argv, proc.returncode, proc.stdout, proc.stderr))
    assert proc.returncode == expected, f"{where}: {shlex.join(argv)}\n{proc.stderr}"


def _command(run: PageRun, text: str, where: str) -> None:
    m = EXIT.search(text)
    expected = int(m.group(1)) if m else 0
    argv = shlex.split(EXIT.sub("", text))
    if argv[0] == "hcmpc":
        _hcmpc(run, argv[1:], expected, where)
    elif argv[0] == "python":
        _python_cmd(run, argv, expected, where)
    else:
        raise AssertionError(f"{where}: no runner for {text!r} (only hcmpc and python)")


def _console(run: PageRun, block: Block) -> None:
    for i, line in enumerate(block.code.splitlines()):
        if line.startswith("$ "):
            _command(run, line[2:], f"{run.page.name}:{block.line + i + 1}")


def setup_command(line: str) -> tuple[list[str], str] | None:
    """``pip install -e ".[a,b]" && CMD`` -> (extras, CMD); None for other lines."""
    m = re.fullmatch(r'pip install -e "\.\[([\w,-]+)\]"(?: && (.+))?', line.strip())
    if not m:
        return None
    return m.group(1).split(","), m.group(2) or ""


def _bash(run: PageRun, block: Block) -> None:
    lines = block.code.strip().splitlines()
    setups = [setup_command(line) for line in lines]
    if any(s is not None for s in setups):
        assert all(s is not None for s in setups), f"{_where(run, block)}: mixed setup block"
        extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
            "optional-dependencies"]
        for i, (names, cmd) in enumerate(s for s in setups if s is not None):
            missing = set(names) - set(extras)
            assert not missing, f"{_where(run, block)}: no extras {missing} in pyproject.toml"
            if cmd.startswith("python -m pytest"):
                ci = (ROOT / ".ci" / "run").read_text()
                assert lines[i].strip() in ci.splitlines(), "CI must run the README's command"
            elif cmd.startswith("mkdocs build"):
                assert cmd == "mkdocs build --strict", cmd
            elif cmd:
                _command(run, cmd, _where(run, block))
        return
    proc = subprocess.run(["bash", "-euo", "pipefail", "-c", block.code], cwd=run.folder,
                          env=_env(run.folder), capture_output=True, text=True, timeout=600,
                          check=False)
    run.bash.append(proc)
    assert proc.returncode == 0, f"{_where(run, block)} failed:\n{block.code}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr


RUNNERS = {"python": _python, "toml": _toml, "console": _console, "bash": _bash}


def run_page(page: Path, folder: Path) -> PageRun:
    """Run every block of ``page`` in ``folder`` (the current directory meanwhile)."""
    import shutil

    shutil.copytree(ROOT / "examples", folder / "examples", dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__"))
    run = PageRun(page, folder)
    old = os.getcwd()
    old_cache = os.environ.get("HCMPC_CACHE_DIR")
    os.environ["HCMPC_CACHE_DIR"] = str(folder / ".cache")
    os.chdir(folder)
    sys.path.insert(0, str(folder))  # modules a page writes, imported by its Python blocks
    before = set(sys.modules)
    try:
        for block in blocks(page):
            assert block.kind in KINDS, f"{_where(run, block)}: no runner for ```{block.kind}"
            runner = RUNNERS.get(block.kind)
            if runner is not None:
                runner(run, block)
    finally:
        sys.path.remove(str(folder))
        for name in set(sys.modules) - before:
            origin = getattr(sys.modules[name], "__file__", None) or ""
            if origin.startswith(str(folder)):
                del sys.modules[name]
        os.chdir(old)
        if old_cache is None:
            os.environ.pop("HCMPC_CACHE_DIR", None)
        else:
            os.environ["HCMPC_CACHE_DIR"] = old_cache
    return run
