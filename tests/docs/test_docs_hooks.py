"""``<!-- hcmpc:result ... -->`` markers: docs numbers come from benchmarks/results/*.json."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "tools" / "docs_hooks.py")
hooks = importlib.util.module_from_spec(spec)
spec.loader.exec_module(hooks)


def test_a_marker_renders_the_measured_number():
    data = json.loads((ROOT / "benchmarks" / "results" / "invariant.json").read_text())
    slowest = max(case["max_s"] for case in data["results"].values())
    page = "took <!-- hcmpc:result invariant.json max results.*.max_s .1f --> s"
    assert hooks.on_page_markdown(page, None, None, None) == f"took {slowest:.1f} s"
    with pytest.raises(KeyError):
        hooks.result("invariant.json", "max", "results.*.no_such_key", ".1f")


def test_the_invariant_sets_page_states_no_typed_timing():
    text = (ROOT / "docs" / "invariant-sets.md").read_text()
    performance = text.split("## Performance")[1].split("##")[0]
    assert "hcmpc:result invariant.json max results.*.max_s" in performance
    assert "10 s" not in performance


def test_the_solver_options_page_is_generated_from_the_declarations():
    from hcmpc.solvers import backend_names, get_backend
    from hcmpc.solvers._docs import MARK

    page = (ROOT / "docs" / "solvers.md").read_text()
    assert MARK in page
    rendered = hooks.on_page_markdown(page, None, None, None)
    assert MARK not in rendered
    for name in backend_names():
        backend = get_backend(name)
        assert f"### {name}" in rendered
        for key, opt in backend.options.items():
            assert f"| `{key}` | {opt.kind} |" in rendered, (name, key)
            if opt.tolerance:
                assert f"| `{key}` | float | > 0, <= {opt.le:g} (looser: refused) |" in rendered
