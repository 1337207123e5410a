"""hcmpc.compilation: the one-line notices name what is compiled (issue 21)."""

from __future__ import annotations

from hcmpc.compilation import describe_build


def test_the_solution_check_kernels_of_two_schedules_are_told_apart() -> None:
    hc = describe_build("hcmpc_check_kernels_X1_X2")
    uc = describe_build("hcmpc_check_kernels_X2")
    assert hc != uc
    assert "of the X1, X2 schedule" in hc and "of the X2 schedule" in uc
    assert describe_build("hcmpc_fatrop_N17_nx12_nu4") == "fatrop solver for N = 17"
