"""Names from a configuration reach the export's files only escaped (issue 30, item 1).

Every name field of an export (the problem's name, built from the schedule's
labels, the segment labels, the state and input names) gets random hostile
text; the generated C must still compile with the text inside comments and
literals only, and the README must carry each name only in its escaped form.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcmpc import MPC, export
from hcmpc.compilation import find_compiler
from hcmpc.examples import scalar
from hcmpc.export.escape import markdown
from hcmpc.export.selfcheck import CHECK_FILE
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets import Box
from hcmpc.sets.schedule import ConstraintSchedule, Segment

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")

HOSTILE = ["*/", "/*", "\n#define x y\n", "\\", '"', "$(shell id)", "`id`", "\x00", "??/", "|",
           "<script>", "\u202e", "é", "%"]
NAME = st.lists(st.one_of(st.sampled_from(HOSTILE), st.text(max_size=6)), min_size=1,
                max_size=6).map(lambda parts: "Q7Z" + "".join(parts) + "Z7Q")  # findable


def _controller(first: str, second: str) -> MPC:
    fam = scalar.problem(5, 3)
    schedule = ConstraintSchedule((Segment(fam.X1, 2, first), Segment(fam.X2, 2, second)),
                                  name=f"MCH({first}:2, {second}:2)")
    return MPC(OptimalControlProblem(fam.dynamics, fam.cost, fam.inputs, schedule))


def _syntax_ok(folder, *files):
    for name in files:
        proc = subprocess.run([find_compiler(), "-std=c99", "-fsyntax-only", "-Wall", "-Werror",
                               "-I", str(folder), str(folder / name)], capture_output=True,
                              text=True, check=False)
        assert proc.returncode == 0, proc.stderr[:2000]


@settings(max_examples=6, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(first=NAME, second=NAME, state=NAME, control=NAME)
def test_every_name_field_is_escaped_in_every_file(tmp_path_factory, first, second, state,
                                                   control):
    out = tmp_path_factory.mktemp("names")
    mpc = _controller(first, second)
    result = export(mpc, out, verify_export=False, state_names=[state], input_names=[control])
    _syntax_ok(out, "hcmpc_controller.c", "hcmpc_ldp.c")
    readme = (out / "README.md").read_text(encoding="utf-8")
    assert markdown(mpc.problem.name) in readme and markdown(state) in readme
    assert markdown(control) in readme
    for name in (first, second, state, control):  # characters Markdown reads never raw
        if any(ch in name for ch in "\n|<`[\x00"):
            assert name not in readme
    makefile = (out / "Makefile").read_text()
    assert all(line == "" or line.startswith(("#", "\t", ".")) or ":" in line or "=" in line
               for line in makefile.splitlines())
    assert result.verification is None


def test_check_program_keeps_the_name_in_a_literal(tmp_path):
    mpc = _controller('*/ "\\n x', "b")
    result = export(mpc, tmp_path / "o", x0=[4.0], steps=5)
    assert result.passed
    _syntax_ok(result.folder, CHECK_FILE)


def test_state_out_of_range_and_non_finite_are_statuses(tmp_path):
    """Issue 30, item 4: never HCMPC_OPTIMAL with a NaN input, whatever the state."""
    result = export(_controller("a", "b"), tmp_path / "o", x0=[4.0], steps=5)
    lib = result.load()
    for x in (8e307, -1e308, 1.7976931348623157e308):
        step = lib.step(np.array([x]))
        assert step.status == "state_out_of_range" and step.u is None
    assert lib.step(np.array([np.nan])).status == "invalid_state"
    assert lib.step(np.array([-np.inf])).status == "invalid_state"
    for x in (1e140, 1e100, 1e20, 4.0, -4.9):
        step = lib.step(np.array([x]))
        if step.success:
            assert np.all(np.isfinite(step.u)) and np.isfinite(step.value)
        else:
            assert step.u is None


def test_declared_range_is_in_the_header_and_the_readme(tmp_path):
    from hcmpc.export.data import export_data, state_range

    mpc = _controller("a", "b")
    result = export(mpc, tmp_path / "o", verify_export=False)
    limit = state_range(export_data(mpc))
    assert f"#define HCMPC_X_MAX {limit!r}" in (result.folder / "hcmpc_controller.h").read_text()
    assert repr(limit) in (result.folder / "README.md").read_text()
    assert 0 < limit < 1e150


def test_box_bounds_appear_in_full_precision(tmp_path):
    fam = scalar.problem(5, 3)
    X1 = Box([-1.0 / 3.0], [np.pi])
    schedule = ConstraintSchedule((Segment(X1, 2, "X1"), Segment(fam.X2, 2, "X2")))
    mpc = MPC(OptimalControlProblem(fam.dynamics, fam.cost, fam.inputs, schedule))
    text = (export(mpc, tmp_path / "o", verify_export=False).folder / "README.md").read_text()
    assert repr(np.pi) in text and repr(1.0 / 3.0) in text
