"""An interrupted a posteriori certification keeps its closed loop, marked partial."""

import json

import pytest

from hcmpc.certificates.evidence import evidence
from hcmpc.cli.main import main
from hcmpc.interrupts import Interrupted, raise_pending


def test_interrupt_during_the_decompositions(tmp_path, monkeypatch, capsys):
    calls = {"n": 0}
    real = evidence.decompose

    def decompose(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(evidence, "decompose", decompose)
    out = tmp_path / "partial.json"
    code = main(["certify", "scalar", "--mode", "a-posteriori", "--out", str(out)])
    assert code == 130
    data = json.loads(out.read_text())
    assert data["partial"] is True and data["interrupted_by"] == "SIGINT"
    assert data["closed_loop"]["steps"] > 0
    assert "3 of" in data["partial_note"]
    err = capsys.readouterr().err
    assert "interrupted by SIGINT" in err and "Traceback" not in err


def test_a_signal_swallowed_by_compiled_code_still_stops(monkeypatch):
    from hcmpc import interrupts

    monkeypatch.setattr(interrupts, "_pending", [15])
    with pytest.raises(Interrupted) as info:
        raise_pending()
    assert info.value.exit_code == 143
    raise_pending()  # cleared: nothing more to raise
