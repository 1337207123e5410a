import os

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")

settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=60, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _no_timed_progress_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    """In-process CLI runs print no "stage took longer than QUIET_S" lines.

    Off a terminal a stage announces itself once it has run for ``QUIET_S`` seconds, so on a
    busy machine a stage that is quick elsewhere adds a line to stderr. Tests that compare
    stderr would then depend on the machine's load; the tests of the progress lines
    themselves set ``QUIET_S`` explicitly.
    """
    from hcmpc.cli import _progress

    monkeypatch.setattr(_progress, "QUIET_S", float("inf"))


@pytest.fixture
def scalar_problem():
    from hcmpc.examples import scalar

    return scalar.problem(5, 3)


@pytest.fixture
def count_units(monkeypatch: pytest.MonkeyPatch):
    """Call it to start counting: the keys of the global method's work units that run in this
    process from then on (a list the call returns)."""
    from hcmpc.certificates.bounds import units

    def start() -> list[str]:
        ran: list[str] = []
        real = units.run_unit
        monkeypatch.setattr(units, "run_unit",
                            lambda ctx, unit: ran.append(unit.key) or real(ctx, unit))
        return ran

    return start
