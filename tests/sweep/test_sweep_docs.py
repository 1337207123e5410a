"""Every code block of docs/sweep.md runs, in order, in one fresh folder."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "sweep.md"
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.DOTALL | re.MULTILINE)


def blocks() -> list[tuple[str, str]]:
    return [(m[1], m[2]) for m in BLOCK.finditer(DOC.read_text(encoding="utf-8"))]


def test_every_block_is_bash_or_python() -> None:
    kinds = [kind for kind, _ in blocks()]
    assert kinds and set(kinds) <= {"bash", "python"}
    assert any("--scheduler" in code and "dask worker" in code for _, code in blocks())


def test_every_block_runs(tmp_path: Path) -> None:
    pytest.importorskip("distributed")  # the cluster block needs the [dask] extra
    pytest.importorskip("pandas")  # the Python block prints a DataFrame
    env = dict(os.environ, HCMPC_CACHE_DIR=str(tmp_path / "cache"),
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("PYTHONWARNINGS", None)
    outputs = []
    for i, (kind, code) in enumerate(blocks()):
        cmd = ["bash", "-euo", "pipefail", "-c", code] if kind == "bash" else \
            [sys.executable, "-c", code]
        proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=300, check=False)
        assert proc.returncode == 0, f"block {i} ({kind}) failed:\n{code}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr, proc.stderr
        outputs.append(proc.stdout)
    first, grown, python, cluster = outputs
    assert first.split()[0] in ("7", "8") and "certified alpha >= 0.9" in first  # N = 6: 0.84
    assert grown.strip().splitlines()[-1] == "4 computed, 4 reused"
    assert python.splitlines()[0] == "0 computed, 8 reused from rows.jsonl"
    assert cluster.startswith("dask 4 [")
    assert (tmp_path / "maps.png").read_bytes().startswith(b"\x89PNG")
