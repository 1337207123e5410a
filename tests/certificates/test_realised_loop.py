"""A posteriori certificates of a closed loop that is not the nominal one (issue 27, item 2).

They are computed along the realised trajectory, at the states the controller was given, and
say so: the ``nominal_loop`` assumption fails with its effect, a note states what is certified,
and a realised ``J`` outside the nominal bounds is a warning, never "a certificate is wrong".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcmpc import simulate
from hcmpc.certificates import certify
from hcmpc.certificates.report.assumptions import EFFECTS, FAILS
from hcmpc.config import load_config

MSD = Path(__file__).resolve().parents[2] / "examples" / "mass_spring_damper.toml"
BOX = {"lower": [-0.01, -0.02], "upper": [0.01, 0.02], "seed": 7}
NOISE = {"std": [0.002, 0.002], "seed": 1}


@pytest.fixture(scope="module")
def msd():
    cfg = load_config(MSD)
    return cfg, cfg.run.controller()


def test_a_posteriori_on_a_disturbed_loop_says_what_it_certifies(msd) -> None:
    cfg, mpc = msd
    x0 = cfg.simulation.x0
    report = certify(mpc, x0=x0, mode="a-posteriori", steps=25, baseline=False,
                     disturbance=BOX, measurement=NOISE)
    check = report.assumptions["nominal_loop"]
    assert check.status == FAILS and check.effect == EFFECTS["nominal_loop", FAILS,
                                                             "a-posteriori"]
    assert "disturbance: uniform" in check.reason and "measurement noise" in check.reason
    assert any("the model's value V_N^Ntilde" in n and "assume the nominal loop" in n
               for n in report.notes)
    run = report.closed_loop
    again = simulate(mpc.certifying(), x0, 25, disturbance=BOX, measurement=NOISE)
    assert np.array_equal(run.states, again.states)  # the realised loop, reproducibly
    assert np.array_equal(run.disturbances, again.disturbances) and np.any(run.disturbances)
    # the decompositions are at the states the controller was given (the measured ones)
    xs = np.array([d.x for d in report.decompositions])
    assert np.allclose(xs, run.measured_states[: len(xs)])
    assert not np.allclose(xs, run.states[: len(xs)])
    assert all(f.level != "error" for f in report.findings)
    assert "the closed loop is the nominal one: plant = model" in str(report)


def test_a_realised_J_outside_the_bounds_is_a_warning(msd) -> None:
    from hcmpc.certificates.report.assumptions import bound_findings

    bounds = {"closed_loop_cost": 10.0, "upper": 5.0, "upper_by": {"alpha_rdp": 5.0}}
    (nominal,) = bound_findings(bounds)
    (realised,) = bound_findings(bounds, nominal=False)
    assert nominal.level == "error" and "a certificate is wrong" in nominal.message
    assert realised.level == "warning" and "not the nominal one" in realised.message
    assert "realised closed-loop cost J = 10" in realised.message


def test_the_nominal_loop_has_no_such_check_and_a_priori_ignores_the_plant(msd) -> None:
    cfg, mpc = msd
    x0 = cfg.simulation.x0
    nominal = certify(mpc, x0=x0, mode="a-posteriori", steps=10, baseline=False)
    assert "nominal_loop" not in nominal.assumptions
    assert not any("nominal loop" in n for n in nominal.notes)
    a_priori = certify(mpc, x0=x0, baseline=False, time_limit=60, disturbance=BOX)
    assert "nominal_loop" not in a_priori.assumptions
    assert any(n.startswith("a priori the certificates and the closed loop") for n in
               a_priori.notes)
    assert a_priori.closed_loop is None or a_priori.closed_loop.nominal


def test_a_reused_report_must_come_from_the_same_loop(msd) -> None:
    from hcmpc.exceptions import ConfigError

    cfg, mpc = msd
    x0 = cfg.simulation.x0
    disturbed = certify(mpc, x0=x0, mode="a-posteriori", steps=10, baseline=False,
                        disturbance=BOX)
    again = certify(mpc, x0=x0, mode="a-posteriori", steps=10, baseline=False,
                    disturbance=BOX, reuse=disturbed, discard="estimate")
    assert again.closed_loop is disturbed.closed_loop
    with pytest.raises(ConfigError, match="ran on another plant"):
        certify(mpc, x0=x0, mode="a-posteriori", steps=10, baseline=False, reuse=disturbed)
