"""Issue 30, item 8: no output of bench or certify lands on an input, code or another output.

Every command derives its outputs from one list (``hcmpc.cli._simulate.OUTPUT_DESTS``:
``--out``, ``--plot``, ``--checkpoint``) and checks them all the same way.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import assert_clean, scalar_config

CERTIFY = ("certify", "--mode", "a-priori", "--steps", "5")


@pytest.fixture
def folder(tmp_path: Path) -> tuple[Path, Path]:
    """A config and the model module beside it (the folder its code references load from)."""
    cfg = scalar_config(tmp_path)
    model = tmp_path / "model.py"
    model.write_text("N = 5\n")
    return cfg, model


def _refused(run, flag: str, *untouched: tuple[Path, str]) -> None:
    assert_clean(run, [2])
    assert f"hcmpc: error: {flag}:" in run.err, run.err
    for path, text in untouched:
        assert path.read_text() == text


def test_bench_out_onto_the_config_is_refused(cli, folder: tuple[Path, Path]) -> None:
    cfg, _ = folder
    before = cfg.read_text()
    run = cli("bench", str(cfg), "--steps", "2", "--repeat", "1", "--out", str(cfg))
    _refused(run, "--out", (cfg, before))
    assert "is the config file" in run.err


def test_bench_out_onto_the_model_module_is_refused(cli, folder: tuple[Path, Path]) -> None:
    cfg, model = folder
    run = cli("bench", str(cfg), "--steps", "2", "--repeat", "1", "--out", str(model))
    _refused(run, "--out", (model, "N = 5\n"))
    assert "Python module file" in run.err


def test_certify_checkpoint_onto_the_config_is_refused(cli, folder: tuple[Path, Path]) -> None:
    cfg, _ = folder
    before = cfg.read_text()
    run = cli(CERTIFY[0], str(cfg), *CERTIFY[1:], "--checkpoint", str(cfg))
    _refused(run, "--checkpoint", (cfg, before))


def test_certify_checkpoint_onto_a_new_module_is_refused(cli, folder: tuple[Path, Path]) -> None:
    cfg, _ = folder
    new = cfg.parent / "fresh.py"
    run = cli(CERTIFY[0], str(cfg), *CERTIFY[1:], "--checkpoint", str(new))
    _refused(run, "--checkpoint")
    assert not new.exists()


def test_certify_checkpoint_and_out_onto_one_file_is_refused(cli, folder: tuple[Path, Path],
                                                             tmp_path: Path) -> None:
    cfg, _ = folder
    both = tmp_path / "both.json"
    run = cli(CERTIFY[0], str(cfg), *CERTIFY[1:], "--checkpoint", str(both), "--out", str(both))
    assert_clean(run, [2])
    assert "give each output its own file" in run.err and not both.exists()
