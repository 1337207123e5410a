"""Issue 30, low items: extreme certificate constants are results, not internal errors.

``--sigma 1e-30`` at N = 12 makes ``C1 C2`` overflow (``log(inf)`` in eq:stabhoriz:
"internal error (OverflowError: cannot convert float infinity to integer)"); a
holdability constant ``c = 1e308`` makes ``delta / (1 - sigma2)`` overflow the same way.
Both now report Theorem 1 as not certified, with the reason.
"""

from __future__ import annotations

import json
import math

from hcmpc.certificates.formulas.closed_form import stabilizing_horizon

from .conftest import assert_clean, scalar_config


def _certify(cli, tmp_path, *args: str) -> dict:
    cfg = scalar_config(tmp_path)
    run = cli("certify", str(cfg), "--json", *args)
    assert_clean(run, [0])
    assert "internal error" not in run.err
    return json.loads(run.out)


def _theorem1(payload: dict) -> dict:
    return payload["certificates"]["alpha_theorem1"]


def test_a_tiny_sigma_at_N_12_is_not_an_internal_error(cli, tmp_path) -> None:
    payload = _certify(cli, tmp_path, "--N", "12", "--Ntilde", "4",
                       "--sigma", "1e-30,1e-30,1e-30,1e-30")
    cert = _theorem1(payload)
    assert cert["status"] == "not certified" and cert["reason"] == "value is not finite"


def test_a_huge_holdability_constant_is_not_an_internal_error(cli, tmp_path) -> None:
    payload = _certify(cli, tmp_path, "--delta", "holdability", "--holdability-c", "1e308",
                       "--epsilon", "1", "--sigma", "auto")
    assert _theorem1(payload)["status"] == "not certified"


def test_the_stabilizing_horizon_is_computed_in_logarithms() -> None:
    # C1 C2 = 1e357 and delta / (1 - sigma2) = 2e308 overflow; their logarithms do not
    big = stabilizing_horizon(7.5e236, 1.8e120, 1e-30, 1e-30, 0.0)
    assert big == math.ceil((math.log(7.5e236) + math.log(1.8e120)) / math.log(1e30))
    assert stabilizing_horizon(1.0, 4.0, 0.46, 0.5, 1e308) == math.ceil(
        (math.log(4.0) + math.log(1e308 + 0.5) - math.log(0.5)) / math.log(1 / 0.5))
