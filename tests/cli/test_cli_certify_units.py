"""``hcmpc certify`` with work units: --checkpoint (resumed by default) after a real SIGTERM.

(``--workers`` and a Dask cluster give the same report: tests/certificates/test_units.py in
Python, benchmarks/certify_units.py on the command line with a real ``dask scheduler``.)
"""

from __future__ import annotations

import json
import os
import signal

from hcmpc.certificates.bounds import units as execution
from hcmpc.cli.main import main

ARGS = ["certify", "mass_spring_damper", "--mode", "a-priori", "--N", "3", "--Ntilde", "2",
        "--steps", "1", "--json"]


def _certs(path):
    data = json.loads(path.read_text())
    return {k: (v["status"], v["value"], v["witness_value"], v["witness_state"], v["reason"])
            for k, v in data["certificates"].items()}, data


def test_sigterm_then_resume_gives_the_uninterrupted_report(tmp_path, monkeypatch, capsys):
    full = tmp_path / "full.json"
    assert main([*ARGS, "--out", str(full)]) == 0
    reference, data = _certs(full)
    units = data["evidence"]["units"]
    real = execution.run_unit
    calls = {"n": 0}

    def term_halfway(ctx, unit):
        calls["n"] += 1
        if calls["n"] == units // 2 + 1:
            os.kill(os.getpid(), signal.SIGTERM)  # the handler of main() raises here
        return real(ctx, unit)

    monkeypatch.setattr(execution, "run_unit", term_halfway)
    ckpt, part = tmp_path / "run.ckpt", tmp_path / "part.json"
    assert main([*ARGS, "--checkpoint", str(ckpt), "--out", str(part)]) == 143
    _, partial = _certs(part)
    assert partial["partial"] is True and partial["interrupted_by"] == "SIGTERM"
    assert partial["evidence"]["units_done"] == units // 2
    assert "work units" in partial["partial_note"]
    monkeypatch.setattr(execution, "run_unit", real)
    resumed = tmp_path / "resumed.json"
    assert main([*ARGS, "--checkpoint", str(ckpt), "--out", str(resumed)]) == 0
    assert _certs(resumed)[0] == reference
    capsys.readouterr()


def test_execution_flags_are_reported_by_name(capsys):
    assert main([*ARGS, "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert main([*ARGS, "--split", "5"]) == 2  # nx = 2: at most nx**2 = 4 cuts
    assert "--split" in capsys.readouterr().err
