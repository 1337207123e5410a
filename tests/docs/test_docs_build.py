"""The documentation builds with MkDocs in strict mode (warnings are errors), when installed.

The README's test command installs the ``docs`` extra, so CI always runs this; without
MkDocs (a plain ``[dev]`` install) it is skipped.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert "WARNING" not in proc.stderr, proc.stderr
    config = (site / "configuration" / "index.html").read_text(encoding="utf-8")
    assert "hcmpc:config-reference" not in config and "holdability_c" in config
    assert "hcmpc simulate" in (site / "cli" / "index.html").read_text(encoding="utf-8")
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    assert "from_statespace" in api and "CertifyOptions" in api
