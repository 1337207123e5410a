"""Progress (a rich display on a terminal, stage lines otherwise) and the --plot figures."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import pytest

from hcmpc.cli import _progress
from hcmpc.cli._progress import Reporter
from hcmpc.cli.main import main


@pytest.fixture(autouse=True)
def private(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_stage_lines_off_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_progress, "QUIET_S", 0.0)
    stream = io.StringIO()
    with Reporter("simulate", stream=stream) as progress:
        progress.stage("loading the config")
        time.sleep(0.5)
        step = progress.steps("closed loop", 100)
        for k in range(1, 101):
            step(k, 100)
            time.sleep(0.005)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "hcmpc: simulate: loading the config..."
    assert any(line.startswith("hcmpc: simulate: closed loop") for line in lines)
    assert len(lines) <= 6


def test_short_stages_print_nothing_off_a_terminal() -> None:
    stream = io.StringIO()
    with Reporter("simulate", stream=stream) as progress:
        progress.stage("quick")
    assert stream.getvalue() == ""


def test_a_terminal_gets_a_rich_display() -> None:
    stream = _Tty()
    with Reporter("certify", stream=stream) as progress:
        assert progress.live is not None
        progress.stage("certifying", 10)
        progress.advance(5)
        _progress.write_line("hcmpc: compiling fatrop solver (first use, cached afterwards)...")
    assert "compiling fatrop solver" in stream.getvalue()
    assert progress.live is None


def test_compile_notices_reach_the_cli(capsys: pytest.CaptureFixture[str]) -> None:
    import logging

    from hcmpc.cli.main import _setup_logging

    _setup_logging(False)
    logging.getLogger("hcmpc.solvers.codegen").info(
        "compiling %s (%s)...", "fatrop solver for N = 5", "first use, cached afterwards",
        extra={"notice": True})
    assert capsys.readouterr().err == ("hcmpc: compiling fatrop solver for N = 5 (first use, "
                                       "cached afterwards)...\n")


def test_simulate_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "scalar", "--plot", "sim.png", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["dt"] is None
    assert "figure written to sim.png" in captured.err
    assert (tmp_path / "sim.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".sim.png.*"))  # atomic: no temporary left


def test_certify_plot_1d_and_refusal_in_3d(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certify", "scalar", "--no-baseline", "--plot", "cert.svg"]) == 0
    assert (tmp_path / "cert.svg").read_text().lstrip().startswith("<?xml")
    capsys.readouterr()
    assert main(["certify", "quadrotor", "--mode", "a-priori", "--no-baseline", "--plot",
                 "q.png"]) == 2  # refused before certifying (a posteriori: any dimension)
    assert "--plot: the certificate figure is drawn for 1-D and 2-D models" in \
        capsys.readouterr().err
    assert not (tmp_path / "q.png").exists()


def test_bench_plot_out_and_every_variant(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "scalar", "--steps", "5", "--repeat", "1", "--backends",
                 "daqp,osqp", "--plot", "bench.png", "--out", "bench.json"]) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / "bench.json").read_text())
    J = data["result"]["results"]["hcmpc-daqp"]["closed_loop_cost"]
    assert f"{J:.10g}" in out and repr(J) not in out and "[N=5,Ntilde=3] (primary)" in out
    assert (tmp_path / "bench.png").stat().st_size > 5_000


def test_missing_peer_gets_an_install_hint() -> None:
    from hcmpc.bench._report import peer_hint

    err = ModuleNotFoundError("No module named 'do_mpc'", name="do_mpc")
    assert 'pip install "hcmpc[bench]"' in peer_hint(err)
    assert peer_hint(ValueError("x")) == ""


def test_simulate_failure_announces_its_file(capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    assert main(["simulate", "scalar", "--x0", "7"]) == 1
    captured = capsys.readouterr()
    assert "closed-loop cost J      n/a   (no step completed)" in captured.out
    assert "written to hcmpc-results/simulate-partial.json (no --out given" in captured.err
    assert (tmp_path / "hcmpc-results" / "simulate-partial.json").is_file()


@pytest.mark.parametrize("name", ["double-integrator", "scalar", "quadrotor"])
def test_bench_rows_of_every_model_build_without_a_sample_time(name: str) -> None:
    """The do-mpc row takes the model's dt, 1.0 for models without one (dt None)."""
    from hcmpc.bench import _methods
    from hcmpc.bench._cases import make_case

    case = make_case(name)
    for variant in case.variants:
        rows = dict(_methods(case, variant, ["daqp", "do-mpc"]))
        assert "do-mpc" in rows
