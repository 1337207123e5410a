"""Every code block of docs/trust-and-faults.md runs, in order, in one fresh folder."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "trust-and-faults.md"
BLOCK = re.compile(r"^```(bash|python)\n(.*?)^```", re.DOTALL | re.MULTILINE)


def blocks(path: Path) -> list[tuple[str, str]]:
    return [(m[1], m[2]) for m in BLOCK.finditer(path.read_text(encoding="utf-8"))]


def test_doc_has_the_blocks_we_run() -> None:
    kinds = [kind for kind, _ in blocks(DOC)]
    assert kinds.count("bash") >= 3 and kinds.count("python") >= 2


def test_every_block_runs(tmp_path: Path) -> None:
    env = dict(os.environ, HCMPC_CACHE_DIR=str(tmp_path / "cache"),
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    for i, (kind, code) in enumerate(blocks(DOC)):
        if kind == "bash":
            cmd = ["bash", "-euo", "pipefail", "-c", code]
        else:
            cmd = [sys.executable, "-c", code]
        proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=300, check=False)
        assert proc.returncode == 0, f"block {i} ({kind}) failed:\n{code}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr, proc.stderr
        if "--N 5,9000" in code:
            assert "['completed', 'error']" in proc.stdout
        if "--steps 100000000" in code:
            assert "converged" in proc.stdout
