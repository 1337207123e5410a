"""``hcmpc bench`` output: absent peers said once, J to ten digits, a default file, any config."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from hcmpc.bench import _report
from hcmpc.bench._cases import config_case
from hcmpc.bench._report import absent_peers, format_table
from hcmpc.cli.main import main
from hcmpc.exceptions import ConfigError

RESULT = {"benchmark": "b", "settings": {"steps": 3, "repeat": 1},
          "variants": {"v1": {"description": "one"}, "v2": {"description": "two"}},
          "results": {"hcmpc-daqp": {"median_ms": 0.01, "closed_loop_cost": 409.83773041738285,
                                     "variants": {"v1": {"median_ms": 0.01,
                                                         "closed_loop_cost": 409.83773041738285},
                                                  "v2": {"median_ms": 0.02,
                                                         "closed_loop_cost": 1.0}}}},
          "absent_peers": {"do-mpc": 'not installed; install it with: pip install "hcmpc[bench]"'}}


def test_an_absent_peer_is_one_line_with_its_install_command():
    text = format_table(RESULT)
    peer_lines = [ln for ln in text.splitlines() if ln.startswith("do-mpc")]
    assert peer_lines == [('do-mpc: skipped, not installed; install it with: '
                          'pip install "hcmpc[bench]"')]  # once, for both variants
    assert "error" not in text
    assert "409.8377304" in text.split() and "409.83773041738285" not in text


def test_absent_peers_reads_the_installed_packages(monkeypatch: pytest.MonkeyPatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "do_mpc" else real(name, *a))
    assert absent_peers(None) == {"do-mpc": "not installed; install it with: "
                                  + _report.PEER_PACKAGES["do_mpc"]}
    assert absent_peers(["daqp"]) == {}


def test_any_config_is_a_benchmark():
    case = config_case("mass-spring-damper")
    assert case.primary == "N=10,Ntilde=4" and case.lq and case.variants[0].x0.tolist() == [0.9, -0.5]
    with pytest.raises(ConfigError, match="bench.name"):
        config_case("no-such-benchmark")


def test_bench_writes_a_default_file_it_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "mass-spring-damper", "--steps", "3", "--repeat", "1",
                 "--backends", "daqp"]) == 0
    err = capsys.readouterr().err
    path = tmp_path / "hcmpc-results" / "bench-mass-spring-damper.json"
    assert f"written to {Path('hcmpc-results') / 'bench-mass-spring-damper.json'}" in err
    assert json.loads(path.read_text())["result"]["results"]["hcmpc-daqp"]["closed_loop_cost"] > 0
