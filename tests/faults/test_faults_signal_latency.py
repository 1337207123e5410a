"""Issue 20, item 5: a signal is acted on at once even inside a long compiled solve."""

from __future__ import annotations

import ctypes
import os
import signal
import threading
import time

import numpy as np
import pytest

from hcmpc import interrupts
from hcmpc.interrupts import Interrupted, interruptible, signals_as_interrupts

libc = ctypes.CDLL(None)


def _compiled_call(seconds: int) -> str:
    """A C call that releases the GIL and does not see signals (as a solver's inner loop)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    libc.sleep(seconds)
    return "done"


def _signal_after(delay: float, sig: int) -> None:
    threading.Timer(delay, os.kill, (os.getpid(), sig)).start()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_inside_a_long_compiled_call_is_acted_on_at_once(sig: int) -> None:
    with signals_as_interrupts():
        _signal_after(0.3, sig)
        start = time.monotonic()
        with pytest.raises(Interrupted) as info:
            interruptible(_compiled_call, 5)
        took = time.monotonic() - start
    assert info.value.signum == sig
    assert took < 1.5  # the call itself takes 5 s


def test_results_and_errors_come_back() -> None:
    assert interruptible(lambda a, b=0: a + b, 2, b=3) == 5
    with pytest.raises(ZeroDivisionError):
        interruptible(lambda: 1 / 0)


@pytest.mark.parametrize("backend", ["daqp", "daqp-fast"])
def test_daqp_solves_large_qps_interruptibly(backend: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from hcmpc.examples import scalar
    from hcmpc.solvers import daqp_, daqp_fast

    solver = daqp_.DaqpSolver if backend == "daqp" else daqp_fast.DaqpFastSolver
    calls: list[str] = []
    real = daqp_.interruptible
    monkeypatch.setattr(daqp_, "interruptible",
                        lambda *a, **k: calls.append("thread") or real(*a, **k))
    x0 = np.array([4.0])
    small = solver(scalar.problem(5, 3).hc(), recall=False)
    reference = small.solve(x0)
    assert calls == [] and reference.success
    monkeypatch.setattr(interrupts, "INTERRUPTIBLE_SIZE", 1)
    large = solver(scalar.problem(5, 3).hc(), recall=False)
    first, again = large.solve(x0), large.solve(x0, warm_start=reference)
    assert calls == ["thread", "thread"] and first.success and again.success
    assert first.value == pytest.approx(reference.value, rel=1e-12)
    assert again.value == pytest.approx(reference.value, rel=1e-12)


def test_every_osqp_setup_and_solve_is_interruptible(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 30, item 11: not only large QPs (a small one ran 44 s before SIGTERM counted)."""
    from hcmpc.examples import scalar
    from hcmpc.solvers import osqp_

    calls: list[str] = []
    real = osqp_.interruptible
    monkeypatch.setattr(osqp_, "interruptible",
                        lambda *a, **k: calls.append("thread") or real(*a, **k))
    x0 = np.array([4.0])
    solver = osqp_.OsqpSolver(scalar.problem(5, 3).hc())
    first = solver.solve(x0)
    again = solver.solve(x0, warm_start=first)
    assert calls == ["thread"] * 3 and first.success and again.success  # setup, two solves
    assert again.value == pytest.approx(first.value, rel=1e-6)


#: a child that makes one long OSQP solve of a QP below INTERRUPTIBLE_SIZE (minutes of
#: iterations at eps 1e-15), saying when it starts
LONG_OSQP = """
import sys, numpy as np
from hcmpc.examples import double_integrator
from hcmpc.interrupts import Interrupted, signals_as_interrupts
from hcmpc.solvers import build_solver
solver = build_solver(double_integrator.problem(150, 75).hc(), "osqp", max_iter=2000000,
                      eps_abs=1e-15, eps_rel=1e-15)
print("solving", flush=True)
try:
    with signals_as_interrupts():
        solver.solve(np.asarray(double_integrator.X0, dtype=float), check=False)
except Interrupted as err:
    sys.exit(err.exit_code)
sys.exit(3)
"""


def test_sigterm_stops_a_long_osqp_solve_at_once() -> None:
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", LONG_OSQP], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "solving"
        time.sleep(1.0)
        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 128 + signal.SIGTERM
    assert took < 2.0


def test_a_slow_sqp_solve_makes_the_next_ones_interruptible(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 30, item 11: the compiled SQP loop does not see signals; once a solve took longer
    than SLOW_SOLVE the solver's next solves run in the worker thread."""
    from pathlib import Path

    from hcmpc.config import load_config
    from hcmpc.solvers import build_solver, sqp

    calls: list[str] = []
    real = sqp.interruptible
    monkeypatch.setattr(sqp, "interruptible",
                        lambda *a, **k: calls.append("thread") or real(*a, **k))
    examples = Path(__file__).resolve().parents[2] / "examples"
    solver = build_solver(load_config(examples / "pendulum" / "pendulum.toml").ocp, "sqp")
    if not solver.compiled:
        pytest.skip("no compiled SQP here")
    x0 = np.array([0.5, 0.0])
    monkeypatch.setattr(interrupts, "SLOW_SOLVE", 0.0)  # every solve counts as slow
    first = solver.solve(x0)
    again = solver.solve(x0)
    assert calls == ["thread"] and first.success and again.success
    assert again.value == pytest.approx(first.value, rel=1e-12)
