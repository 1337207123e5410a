"""``progress=True`` in Python (hcmpc.progress): certify, simulate and sweep draw a bar."""

from __future__ import annotations

import pytest

from hcmpc import HCMPC, simulate
from hcmpc.certificates import certify
from hcmpc.examples import scalar
from hcmpc.exceptions import ConfigError
from hcmpc.progress import progress_callback
from hcmpc.sweep import sweep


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
