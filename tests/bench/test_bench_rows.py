"""Every row of ``hcmpc bench``: a timing, never an exception text (issue 29, item 4)."""

from __future__ import annotations

import re
import shutil

import pytest

from hcmpc.bench import format_table, run
from hcmpc.cli.main import main

#: what an exception leaves in a row: a class name and its message
EXCEPTION_TEXT = re.compile(r"\w+(Error|Exception)\b|build failed|Traceback|has no attribute")


def _rows(result: dict) -> dict[str, dict]:
    """Every row of every variant (the primary's at the top, the others under ``variants``)."""
    rows = {}
    for row, data in result["results"].items():
        rows[row] = data
        for label, other in data.get("variants", {}).items():
            rows[f"{label}/{row}"] = other
    return rows


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="export-c needs a C compiler")
def test_no_backend_row_carries_an_exception_text() -> None:
    result = run("scalar", steps=3, repeat=1)
    rows = _rows(result)
    assert "hcmpc-export-c" in rows and "hcmpc-daqp" in rows
    for name, data in rows.items():
        assert not data.get("error"), (name, data.get("error"))
        assert data.get("build_s") is not None, name
        assert not EXCEPTION_TEXT.search(str(data)), (name, data)
    assert rows["hcmpc-export-c"]["compile_s"] >= 0.0  # its build time, like the compiled ones
    assert not EXCEPTION_TEXT.search(format_table(result))


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="export-c needs a C compiler")
def test_cli_export_c_row_reports_its_build_time(tmp_path, capsys) -> None:
    out = tmp_path / "bench.json"
    code = main(["bench", "scalar", "--backends", "export-c,daqp", "--steps", "5", "--repeat",
                 "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    line = next(ln for ln in text.splitlines() if ln.startswith("hcmpc-export-c"))
    assert not EXCEPTION_TEXT.search(text) and line.split()[-1] != "-", line
