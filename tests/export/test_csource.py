"""The generated C text: exact constants, the status codes of :class:`Status`, the Makefile."""

from __future__ import annotations

import re

import numpy as np

from hcmpc import HCMPC
from hcmpc.examples import scalar
from hcmpc.export.csource import CFLAGS, _array, controller, header, makefile, write_sources
from hcmpc.export.data import export_data
from hcmpc.export.status import C_CODES, INVALID_STATE, decode
from hcmpc.solution import Status


def test_arrays_round_trip_every_double_exactly():
    values = np.array([np.pi, -1e-300, 1.0 / 3.0, 2.0**-52, 12345.678901234567])
    text = _array("A", values)
    parsed = [float(t) for t in re.findall(r"[-+0-9.e]+(?=[,\n])", text.split("{")[1])]
    assert parsed == values.tolist()


def test_empty_array_is_valid_c():
    assert "[1] = {0.0}" in _array("E", np.zeros((0, 3)))


def test_header_declares_every_status_once():
    data = export_data(HCMPC(scalar.problem(5, 3)))
    text = header(data, "stamp")
    for status, code in C_CODES.items():
        assert text.count(f"HCMPC_{status.name} = {code},") == 1
    assert f"HCMPC_INVALID_STATE = {INVALID_STATE}," in text
    assert "#define HCMPC_NX 1" in text and "#define HCMPC_NU 1" in text


def test_decode_inverts_the_codes():
    assert all(decode(code) is status for status, code in C_CODES.items())
    assert decode(INVALID_STATE) == "invalid_state"


def test_controller_names_its_stamp_and_arrays(tmp_path):
    data = export_data(HCMPC(scalar.problem(5, 3)))
    text = controller(data, "generated for a test")
    assert text.startswith("/* generated for a test */")
    for name in data.arrays():
        assert f"static const double {name}[" in text
    files = {p.name for p in write_sources(tmp_path, data, "s")}
    assert files == {"hcmpc_controller.c", "hcmpc_controller.h", "hcmpc_ldp.c", "hcmpc_ldp.h",
                     "Makefile"}


def test_makefile_uses_the_verification_flags():
    assert f"CFLAGS ?= {' '.join(CFLAGS)}" in makefile()
    assert Status.OPTIMAL in C_CODES and C_CODES[Status.OPTIMAL] == 0


def test_status_codes_are_declared_once_for_header_names_readme_and_docs():
    """The refusals of issue 30 item 4 beside the statuses, from hcmpc.export.status alone."""
    from pathlib import Path

    from hcmpc.export.status import OUT_OF_RANGE, REFUSALS, table

    data = export_data(HCMPC(scalar.problem(5, 3)))
    text, source = header(data, "stamp"), controller(data, "stamp")
    for code, (enum, name, _) in REFUSALS.items():
        assert f"{enum} = {code}," in text and f'case {enum}: return "{name}";' in source
        assert decode(code) == name
    assert "HCMPC_X_MAX" in text and f"{REFUSALS[OUT_OF_RANGE][0]}" in source
    docs = (Path(__file__).resolve().parents[2] / "docs" / "deploying.md").read_text()
    for enum, code, name, meaning in table():
        assert f"| `{enum}` | {code} | `{name}` | {meaning} |" in docs
