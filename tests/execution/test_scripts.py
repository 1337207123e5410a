"""The "From Python" block of docs/sweep.md pasted into a plain script (no ``__main__`` guard)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^## From Python\n.*?^```python\n(.*?)^```", re.DOTALL | re.MULTILINE)


def _script(tmp_path: Path, extra: str) -> Path:
    code = BLOCK.search((ROOT / "docs" / "sweep.md").read_text(encoding="utf-8"))[1]
    assert "__main__" not in code and "sweep(" in code
    path = tmp_path / "script.py"
    if extra:  # the same block, its sweep() given more keywords
        code = code.replace("from hcmpc.sweep import sweep\n", "from functools import partial\n"
                            "from hcmpc.sweep import sweep\n"
                            f"sweep = partial(sweep, {extra})\n", 1)
        assert "partial" in code
    path.write_text(code)
    return path


def _run(path: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, HCMPC_CACHE_DIR=str(path.parent / "cache"))
    return subprocess.run([sys.executable, path.name], cwd=path.parent, env=env,
                          capture_output=True, text=True, timeout=300, check=False)


def test_with_the_default_workers_the_script_gives_the_rows(tmp_path: Path) -> None:
    pytest.importorskip("pandas")
    proc = _run(_script(tmp_path, ""))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout.splitlines()[0] == "8 computed, 0 reused from rows.jsonl"


def test_with_two_workers_the_script_gives_one_clear_error(tmp_path: Path) -> None:
    proc = _run(_script(tmp_path, "workers=2"))
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("hcmpc.exceptions.ExecutionError: ")
    assert 'if __name__ == "__main__":' in last and "workers=1" in last
    assert "died" not in proc.stderr and proc.stdout == ""
    assert not (tmp_path / "rows.jsonl").exists() or (tmp_path / "rows.jsonl").read_text() == ""
