"""``hcmpc reproduce``'s readable summary names its files (not ``[7 values]``)."""

from __future__ import annotations

from hcmpc.cli._commands import _reproduce_lines


def test_reproduce_summary_lists_the_file_names():
    files = [f"/tmp/out/scalar/{n}" for n in ("a.png", "b.png", "c.png", "d.png", "e.png",
                                              "report.md", "results.json")]
    lines = _reproduce_lines({"name": "scalar", "runtime_s": 1.0, "files": files})
    line = next(ln for ln in lines if ln.startswith("files"))
    assert "values]" not in line and "report.md" in line and "results.json" in line
    assert "/tmp/out" not in line
