"""``progress=True`` in Python (hcmpc.progress): a bar on a terminal, plain lines elsewhere."""

from __future__ import annotations

import io
import sys
import types

import pytest

from hcmpc import HCMPC, simulate
from hcmpc import progress as progress_module
from hcmpc.certificates import certify
from hcmpc.examples import scalar
from hcmpc.exceptions import ConfigError
from hcmpc.progress import EVERY_S, Lines, live_display, progress_callback
from hcmpc.sweep import SweepProgress, sweep


def test_progress_true_gives_the_same_results():
    mpc = HCMPC(scalar.problem(5, 3))
    quiet = certify(mpc, x0=[5.0], baseline=False, simulate=False)
    shown = certify(mpc, x0=[5.0], baseline=False, simulate=False, progress=True)
    assert shown["alpha_implicit"].value == quiet["alpha_implicit"].value
    assert simulate(mpc, [5.0], 50, progress=True).closed_loop_cost == \
        simulate(mpc, [5.0], 50).closed_loop_cost
    assert sweep("scalar", N=[5], Ntilde=[3], workers=1, certify=False,
                 progress=True).rows[0].status == "completed"


def test_a_callable_is_called_and_passed_on():
    seen: list = []
    certify(HCMPC(scalar.problem(5, 3)), x0=[5.0], baseline=False, simulate=False,
            progress=lambda message, fraction: seen.append((message, fraction)))
    assert seen and all(0.0 <= f <= 1.0 for _, f in seen)  # the a priori evidence reports now
    with progress_callback(print, "x", "steps") as cb:
        assert cb is print


def test_anything_else_is_refused():
    with pytest.raises(ConfigError, match="progress"), progress_callback("yes", "x", "steps"):
        pass
    with progress_callback(None, "x", "steps") as cb:
        assert cb is None


# -- issue 29: progress without a terminal, in a notebook, labels that name what they bound ----


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_progress_true_prints_plain_lines_on_a_pipe(capsys):
    mpc = HCMPC(scalar.problem(5, 3))
    simulate(mpc, [5.0], 50, progress=True, stop_at_convergence=False)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("hcmpc: simulate: step 1 of 50")
    assert err[-1].startswith("hcmpc: simulate: step 50 of 50")
    assert 2 < len(err) <= 12  # one per tenth, not one per step
    certify(mpc, x0=[5.0], baseline=False, simulate=False, progress=True)
    assert capsys.readouterr().err.startswith("hcmpc: certify: ")


def test_a_notebook_gets_lines_not_a_live_display(monkeypatch, capsys):
    class ZMQInteractiveShell:  # what get_ipython() returns in a Jupyter kernel
        pass

    fake = types.ModuleType("IPython")
    fake.get_ipython = lambda: ZMQInteractiveShell()
    assert live_display(_Tty())  # a terminal: the rich bar
    monkeypatch.setitem(sys.modules, "IPython", fake)
    monkeypatch.setattr(sys, "stderr", _Tty())  # even where stderr claims to be a terminal
    assert not live_display(sys.stderr)
    with progress_module.progress_callback(True, "simulate", "steps") as cb:
        assert isinstance(cb.__self__, Lines)
        cb(1, 4)
    assert sys.stderr.getvalue().startswith("hcmpc: simulate: step 1 of 4")
    assert "ipywidgets" not in capsys.readouterr().err


def test_lines_are_count_based_and_time_based_with_an_injected_clock():
    clock, stream = _Clock(), io.StringIO()
    lines = Lines("sweep", stream, clock=clock)
    lines.steps(1, 1000)  # the first report
    for done in range(2, 50):  # under a tenth, no time passing: nothing more
        lines.steps(done, 1000)
    assert len(stream.getvalue().splitlines()) == 1
    clock.now += EVERY_S  # a slow stretch: a line at the next report, whatever the count
    lines.steps(51, 1000)
    assert stream.getvalue().splitlines()[-1] == \
        f"hcmpc: sweep: step 51 of 1000 ({EVERY_S:.0f} s elapsed)"
    lines.steps(100, 1000)  # a tenth
    lines.steps(1000, 1000)  # the end
    assert len(stream.getvalue().splitlines()) == 4


def _progress(done: int, total: int = 100, stage: str = "row") -> SweepProgress:
    return SweepProgress(stage, "serial", 1, done, total, done // 10, total // 10, done, 0,
                         float(done), None, None)


def test_a_long_sweep_reports_at_least_every_EVERY_S_seconds():
    """Issue 29: a 23-minute sweep was silent for 6 minutes (a line per tenth of the rows)."""
    from hcmpc.cli._sweep import SweepBar

    clock, stream = _Clock(), io.StringIO()
    bar = SweepBar(None, stream, clock=clock, watch=False)
    bar(_progress(0, stage="start"))
    bar(_progress(1))
    count = len(stream.getvalue().splitlines())
    clock.now += EVERY_S - 1
    bar(_progress(2))
    bar.tick()
    assert len(stream.getvalue().splitlines()) == count  # not yet due
    clock.now += 1
    bar.tick()  # no row finished for EVERY_S seconds: the watcher's line
    assert stream.getvalue().splitlines()[-1].endswith(", computing")
    clock.now += EVERY_S
    bar(_progress(3))  # a row after a quiet stretch: a line though no tenth was crossed
    assert "(3/100 rows)" in stream.getvalue().splitlines()[-1]
    bar.close()


def test_cli_stage_lines_repeat_at_least_every_EVERY_S_seconds(monkeypatch):
    from hcmpc.cli import _progress
    from hcmpc.cli._progress import Reporter

    QUIET_S = 2.0
    monkeypatch.setattr(_progress, "QUIET_S", QUIET_S)  # conftest silences stage lines
    clock, stream = _Clock(), io.StringIO()
    rep = Reporter("certify", stream, clock=clock)
    rep.stage("global evidence", total=1000)
    assert rep.tick() is None
    clock.now += QUIET_S
    assert rep.tick() == "hcmpc: certify: global evidence... (0 of 1000)"
    rep.advance(10)
    clock.now += EVERY_S - 1
    assert rep.tick() is None
    clock.now += 1
    assert rep.tick() == (f"hcmpc: certify: global evidence (10 of 1000), "
                          f"{round(QUIET_S + EVERY_S)} s so far")


def test_the_global_progress_line_names_alpha_implicit_with_its_value():
    """Issue 29: the line said implicit_alpha <= 0.873 (the ratio, 1 - alpha) for alpha 0.127."""
    seen: list[str] = []
    report = certify(HCMPC(scalar.problem(5, 3)), method="global", baseline=False,
                     progress=lambda message, fraction: seen.append(message))
    alpha = report["alpha_implicit"].value
    last = seen[-1]
    assert "implicit_alpha <=" not in last and "alpha_implicit >= " in last
    shown = float(last.split("alpha_implicit >= ")[1].split()[0])
    assert shown == pytest.approx(alpha, abs=1e-6)
