"""``hcmpc export``: sources written, compiled, verified; a nonlinear model exits 2."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from hcmpc.cli.main import main
from hcmpc.compilation import find_compiler

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "cache"))


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_export_writes_a_verified_library_that_make_builds(tmp_path, capsys):
    out = tmp_path / "ctrl"
    code = main(["export", "scalar", "--N", "6", "--Ntilde", "3", "--out", str(out), "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0
    assert payload["verification"]["passed"] and payload["verification"]["input_error"] <= 1e-8
    assert payload["certificates"]["alpha_implicit"]["status"] == "certified"
    readme = (out / "README.md").read_text()
    assert payload["config_sha256"] in readme and "alpha_implicit" in readme
    assert "HC(N=6, Ntilde=3)" in (out / "hcmpc_controller.h").read_text()
    if shutil.which("make"):
        for built in out.glob("*.so"):
            built.unlink()
        subprocess.run(["make", "-C", str(out)], check=True, capture_output=True)
        assert (out / "libhcmpc_controller.a").exists()


def test_nonlinear_model_exits_2_with_one_line(tmp_path, capsys):
    code = main(["export", str(ROOT / "examples/pendulum/pendulum.toml"), "--out",
                 str(tmp_path / "p")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and "linear-quadratic problems only" in err
    assert not (tmp_path / "p").exists()


def test_config_hash_changes_with_the_overrides(tmp_path):
    from hcmpc.cli._export import config_hash

    path = ROOT / "examples/scalar.toml"
    assert config_hash(str(path), {"horizon": {"N": 6}}) != config_hash(str(path), {})
    assert config_hash(str(path), {"horizon": {"N": None}}) == config_hash(str(path), {})


def test_no_verify_writes_the_sources_only(tmp_path, capsys):
    out = tmp_path / "src-only"
    assert main(["export", "scalar", "--out", str(out), "--no-verify", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["verification"] is None and payload["certificates"] is None
    assert not (out / "hcmpc_check.c").exists() and not list(out.glob("*.so"))
    readme = (out / "README.md").read_text()
    assert "Not verified" in readme and "Nothing here is certified" in readme
