"""Issue 10, item 3: nothing computed is lost (atomic files, fallbacks, partial results)."""

from __future__ import annotations

import errno
import json
import os
import signal
from pathlib import Path

import pytest

from hcmpc import _io
from hcmpc.cli import _output

from .conftest import assert_clean, interrupt_child, scalar_config


def _only_complete_files(folder: Path) -> None:
    """No temporary leftovers; every JSON parses; every PNG is whole."""
    for path in folder.rglob("*"):
        assert not path.name.endswith(".tmp"), path
        if path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".png":
            data = path.read_bytes()
            assert data.startswith(b"\x89PNG") and data.rstrip(b"\x00").endswith(b"IEND\xaeB`\x82")


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "a.json"
    target.write_text("old")

    def boom(handle):
        handle.write("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError):
        _io.atomic_write(target, boom)
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["a.json"]


def _refuse_under(monkeypatch: pytest.MonkeyPatch, folder: Path | None, code: int) -> None:
    """Writes below ``folder`` (None: everywhere) fail with ``code`` (full disk, read-only)."""
    real = _output.atomic_write_text

    def write(path, text, mode=None):
        if folder is None or Path(path).resolve().is_relative_to(folder.resolve()):
            raise OSError(code, os.strerror(code))
        return real(path, text, mode)

    monkeypatch.setattr(_output, "atomic_write_text", write)


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_unwritable_out_still_prints_and_saves_elsewhere(code: int, cli, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    out_dir = tmp_path / "out"
    _refuse_under(monkeypatch, out_dir, code)
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(out_dir / "r.json"))
    assert_clean(run, [0])  # the run's own exit status
    assert "V_5^3(x0)               409.8377281947" in run.out
    (line,) = run.err_lines
    assert line.startswith("hcmpc: warning: cannot write") and os.strerror(code) in line
    saved = Path(line.split("was written to ")[1].split(" instead")[0])
    assert json.loads(saved.read_text())["value_initial"] == pytest.approx(409.8377281947)
    saved.unlink()


def test_nowhere_to_write_still_prints_the_result(cli, monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path: Path) -> None:
    _refuse_under(monkeypatch, None, errno.ENOSPC)
    run = cli("simulate", "scalar", "--steps", "5", "--json", "--out", str(tmp_path / "r.json"))
    assert_clean(run, [0])
    assert json.loads(run.out)["steps"] == 5
    assert "could not be saved elsewhere either" in run.err and len(run.err_lines) == 1


def test_infeasible_run_in_a_read_only_folder_keeps_its_diagnosis(
        cli, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _refuse_under(monkeypatch, tmp_path / "work", errno.EROFS)
    run = cli("simulate", "scalar", "--x0", "7")
    assert_clean(run, [1])
    assert "infeasible at step 0" in run.out  # the summary names the failure
    assert "partial data (0 completed steps) written to" in run.err
    assert "Read-only file system" in run.err


def test_out_equal_to_the_config_is_refused(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path)
    before = cfg.read_text()
    for command in (["simulate", str(cfg)], ["sweep", str(cfg), "--N", "5", "--Ntilde", "3"]):
        run = cli(*command, "--out", str(cfg))
        assert_clean(run, [2])
        assert run.err_lines == [(f"hcmpc: error: --out: {str(cfg)!r} is the config file ({cfg}); "
                                 "writing there would overwrite it; choose another output file")]
    assert cfg.read_text() == before


def test_reproduce_out_that_is_a_file_or_unwritable(cli, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    existing = tmp_path / "existing"
    existing.write_text("keep me")
    run = cli("reproduce", "scalar", "--out", str(existing))
    assert_clean(run, [2])
    assert run.err_lines == [(f"hcmpc: error: reproduce.out_dir: {str(existing)!r} exists and is "
                             "not a directory; give --out a folder (new or existing)")]
    assert existing.read_text() == "keep me"
    import tempfile

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    run = cli("reproduce", "scalar", "--out", str(tmp_path / "ro"))
    assert_clean(run, [2])
    assert len(run.err_lines) == 1 and "Read-only file system" in run.err


def test_sweep_keeps_completed_rows_when_a_pair_fails(cli, tmp_path: Path) -> None:
    out = tmp_path / "sweep.json"
    run = cli("sweep", "scalar", "--N", "5,9000", "--Ntilde", "3", "--steps", "5",
              "--no-certify", "--out", str(out))
    assert_clean(run, [1])
    rows = json.loads(out.read_text())["rows"]
    assert [r["status"] for r in rows] == ["completed", "error"]
    assert rows[0]["value_initial"] == pytest.approx(409.8377281947)
    assert "HCMPC_MAX_HORIZON" in rows[1]["message"]
    assert run.err_lines[-1].startswith("hcmpc: error: 1 of 2 closed loops did not complete")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_simulate_writes_the_partial_run(sig: int, tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    run = interrupt_child(["simulate", "scalar", "--steps", "1000000", "--no-stop-at-convergence",
                           "--out", str(out)], cwd=tmp_path, sig=sig, after=30)
    assert_clean(run, [128 + sig])
    data = json.loads(out.read_text())
    assert data["partial"] is True and data["status"] == "interrupted"
    assert data["interrupted_by"] == signal.Signals(sig).name
    assert data["steps"] >= 29 and len(data["states"]) == data["steps"] + 1
    assert data["value_initial"] == pytest.approx(409.8377281947)
    assert f"interrupted by {signal.Signals(sig).name}: partial data" in run.err
    _only_complete_files(tmp_path)


def test_sigint_during_sweep_keeps_the_completed_rows(tmp_path: Path) -> None:
    out = tmp_path / "sweep.json"
    # --workers 1: in this process, where the child's patched HCMPC.solve counts the solves;
    # each row runs its closed loop twice (the second one times the warm solvers)
    run = interrupt_child(["sweep", "scalar", "--N", "5,6,7,8", "--Ntilde", "3", "--no-certify",
                           "--workers", "1", "--out", str(out)], cwd=tmp_path,
                          after=350)  # in the third pair (solves 315-396)
    assert_clean(run, [130])
    data = json.loads(out.read_text())
    assert data["partial"] is True and data["interrupted_by"] == "SIGINT"
    assert [(r["N"], r["status"]) for r in data["rows"]] == [(5, "completed"), (6, "completed")]
    assert data["rows"][0]["value_initial"] == pytest.approx(409.8377281947)
    assert "interrupted by SIGINT: 2 completed rows written to" in run.err
    _only_complete_files(tmp_path)


def test_sigint_during_reproduce_marks_the_folder_partial(tmp_path: Path) -> None:
    out = tmp_path / "rep"
    run = interrupt_child(["reproduce", "scalar", "--fast", "--out", str(out)], cwd=tmp_path,
                          after=400)
    assert_clean(run, [130])
    assert f"partial results in {out}" in run.err
    data = json.loads((out / "results.json").read_text())
    assert data["partial"] is True and data["interrupted_by"] == "SIGINT"
    report = (out / "report.md").read_text()
    assert "interrupted by SIGINT" in report
    for name in data["figures_written"]:  # the report lists only complete figures
        assert (out / name).is_file() and f"- {name}" in report
    _only_complete_files(tmp_path)


def test_interrupted_figure_leaves_no_file_and_the_report_lists_only_complete_ones(
        cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hcmpc import reproduce
    from hcmpc.reproduce import _common

    plt = _common.pyplot()

    def runner(out_dir: Path, fast: bool, progress) -> dict:
        fig = plt.figure()
        plt.plot([0, 1], [0, 1])
        _common.save(fig, out_dir, "first.png")
        fig = plt.figure()
        real = fig.savefig

        def half_then_interrupt(path, **kwargs):  # SIGINT while the PNG is being written
            real(path, **kwargs)
            Path(path).write_bytes(Path(path).read_bytes()[:100])
            raise KeyboardInterrupt

        fig.savefig = half_then_interrupt
        _common.save(fig, out_dir, "second.png")
        raise AssertionError("not reached")

    monkeypatch.setattr(reproduce, "_runner", lambda name: runner)
    out = tmp_path / "rep"
    (out).mkdir()
    (out / "report.md").write_text("a complete report of an earlier run")
    run = cli("reproduce", "scalar", "--out", str(out))
    assert_clean(run, [130])
    assert run.err_lines[-1] == f"hcmpc: interrupted by SIGINT; partial results in {out}"
    assert sorted(p.name for p in out.iterdir()) == ["first.png", "report.md", "results.json"]
    data = json.loads((out / "results.json").read_text())
    assert data["partial"] is True and data["figures_written"] == ["first.png"]
    report = (out / "report.md").read_text()
    assert "- first.png" in report and "second.png" not in report
    _only_complete_files(out)
