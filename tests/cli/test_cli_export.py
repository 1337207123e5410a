"""``hcmpc export``: sources written, compiled, verified; a model without C kernels exits 2."""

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


def test_a_model_without_c_kernels_exits_2_with_one_line(tmp_path, capsys, monkeypatch):
    """A nonlinear model is exported as the SQP (tests/export/test_nonlinear.py); one whose
    kernels CasADi cannot generate is refused before any work."""
    from hcmpc.transcription import sqp_kernels

    def refuse(layout):
        raise RuntimeError("code generation not supported for Callback")

    monkeypatch.setattr(sqp_kernels, "kernel_set", refuse)
    code = main(["export", str(ROOT / "examples/pendulum/pendulum.toml"), "--out",
                 str(tmp_path / "p")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and "cannot be exported as C" in err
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


def _evil(tag: str, marker: Path) -> str:
    """A name that, unescaped, closes the stamp comment and defines a constructor."""
    return (f"*/\n#ifndef {tag}\n#define {tag}\nextern int system(const char *);\n"
            f"__attribute__((constructor)) static void {tag.lower()}(void) "
            f"{{ system(\"touch {marker}\"); }}\n#endif\n/*")


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_a_label_or_set_name_cannot_run_code_at_export(tmp_path, capsys):
    """Issue 30, item 1: on the old code the verification's dlopen ran both constructors."""
    label, key = _evil("PWN", tmp_path / "MARKER"), _evil("PWN2", tmp_path / "MARKER2")
    text = (ROOT / "examples/scalar_schedule.toml").read_text()
    text = text.replace('[sets.middle]', f'[sets.{json.dumps(key)}]')
    text = text.replace('set = "middle"', f'set = {json.dumps(key)}')
    text = text.replace('set = "X1"\nlength = 2', f'set = "X1"\nlength = 2\nlabel = {json.dumps(label)}')
    config = tmp_path / "evil.toml"
    config.write_text(text)
    out = tmp_path / "ctrl"
    assert main(["export", str(config), "--out", str(out), "--steps", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verification"]["passed"]
    assert not (tmp_path / "MARKER").exists() and not (tmp_path / "MARKER2").exists()
    header = (out / "hcmpc_controller.h").read_text()
    assert "constructor" in header and "#ifndef PWN" not in header
    readme = (out / "README.md").read_text()
    assert "\n#ifndef PWN" not in readme
    if shutil.which("make"):  # the Makefile and the self-check build and pass
        subprocess.run(["make", "-C", str(out), "check"], check=True, capture_output=True)
    assert not (tmp_path / "MARKER").exists() and not (tmp_path / "MARKER2").exists()


def _named_invariant(tmp_path: Path) -> Path:
    text = (ROOT / "examples/double_integrator_invariant.toml").read_text()
    text = text.replace('B = [[0.02], [0.2]]', 'B = [[0.02], [0.2]]\ndt = 0.2\n'
                        'states = ["position p", "velocity v"]\ninputs = ["acceleration a"]')
    config = tmp_path / "named.toml"
    config.write_text(text)
    return config


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_readme_stands_alone_and_progress_goes_to_stderr(tmp_path, capsys, monkeypatch):
    """Issue 29, items 2-3: names, bounds, dt, the link line, status codes, certify flags."""
    from hcmpc.cli import _progress
    from hcmpc.export.status import table

    monkeypatch.setattr(_progress, "QUIET_S", 0.0)  # every stage prints a line on a pipe
    told: list[str] = []
    for name in ("stage", "fraction"):  # what reaches the reporter, beside what it prints
        real = getattr(_progress.Reporter, name)
        monkeypatch.setattr(_progress.Reporter, name,
                            lambda self, text, *a, _real=real: (told.append(text),
                                                                _real(self, text, *a))[1])
    out = tmp_path / "ctrl"
    code = main(["export", str(_named_invariant(tmp_path)), "--out", str(out), "--steps", "30",
                 "--sigma", "auto", "--aux-backend", "daqp", "--json"])
    captured = capsys.readouterr()
    assert code == 0
    assert "hcmpc: export: " in captured.err  # lines on stderr, stdout is the JSON alone
    assert any(t.startswith("certifying") for t in told)
    assert any(t.startswith("verifying: closed loop") for t in told)
    payload = json.loads(captured.out)
    assert payload["certificates"]["alpha_rdp"]["status"] != "not applicable"  # --sigma used
    readme = (out / "README.md").read_text()
    assert "cc -std=c99 -O2 -I. main.c libhcmpc_controller.a -lm" in readme
    assert "x[0] = position p" in readme and "u[0] = acceleration a" in readme
    assert "dt: 0.2 s" in readme
    for forbidden in ("InvariantPolytope(", "array(", "Result(", "InvariantSetResult"):
        assert forbidden not in readme
    for enum, value, name, _ in table():
        assert f"| `{enum}` | {value} | `{name}` |" in readme
    assert "| input | lower | upper |" in readme and "| acceleration a | -2.0 | 2.0 |" in readme
    header = next(line for line in readme.splitlines() if line.startswith("| row | position p"))
    assert "previous" not in header  # no all-zero E_prev columns


def test_export_never_writes_onto_its_config(tmp_path, capsys):
    """Issue 30, item 8: a config named README.md inside --out is refused before any work."""
    out = tmp_path / "ctrl"
    out.mkdir()
    config = out / "README.md"
    config.write_text((ROOT / "examples/scalar.toml").read_text())
    before = config.read_bytes()
    assert main(["export", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "README.md" in err and "config file" in err
    assert config.read_bytes() == before and sorted(p.name for p in out.iterdir()) == ["README.md"]


def test_a_horizon_too_long_for_the_export_is_one_clear_error(tmp_path, capsys):
    """Issue 30, low: --N 5000 used to run for minutes and gigabytes, then fail inside."""
    assert main(["export", "scalar", "--N", "5000", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--N" in err and "at most 1000" in err
    assert not (tmp_path / "o").exists()


USER_MODULE = """
from hcmpc import HCMPCProblem
from hcmpc.models import LinearDynamics, QuadraticCost
from hcmpc.sets import Box


def build():
    return HCMPCProblem(LinearDynamics([[1.5]], [[1.0]]), QuadraticCost([[1.0]], [[16.0]]),
                        Box([-5.0], [5.0]), Box([-5.0], [5.0]), Box([-15.0], [15.0]), 5, 3)
"""


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_out_holding_the_config_and_its_model_module_keeps_both(tmp_path, capsys):
    """Issue 30, item 8: --out is the folder of the config and of the .py its model loads."""
    (tmp_path / "mymodel.py").write_text(USER_MODULE)
    config = tmp_path / "m.toml"
    config.write_text('[model]\nkind = "mymodel:build"\n[simulation]\nx0 = [4.0]\nsteps = 20\n')
    inputs = {p.name: p.read_bytes() for p in (config, tmp_path / "mymodel.py")}
    assert main(["export", str(config), "--out", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verification"]["passed"]
    assert {n: (tmp_path / n).read_bytes() for n in inputs} == inputs
    assert (tmp_path / "README.md").is_file() and not list(tmp_path.glob(".hcmpc-export-*"))


def test_export_takes_the_execution_flags_of_certify(tmp_path, capsys, monkeypatch):
    """--workers/--scheduler reach the certify call of an export, checked as in certify."""
    import hcmpc.certificates as certificates

    seen = {}

    def fake_certify(mpc, options, **kw):
        seen["execution"] = kw["execution"]
        raise SystemExit(0)  # the flags were delivered; no need to certify or compile

    monkeypatch.setattr(certificates, "certify", fake_certify)
    with pytest.raises(SystemExit):
        main(["export", "scalar", "--workers", "2", "--out", str(tmp_path / "a")])
    assert seen["execution"].workers == 2 and seen["execution"].kind == "process"
    code = main(["export", "scalar", "--workers", "0", "--out", str(tmp_path / "b")])
    assert code == 2 and "--workers" in capsys.readouterr().err
    code = main(["export", "scalar", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1",
                 "--out", str(tmp_path / "c")])
    assert code == 2 and "--workers" in capsys.readouterr().err
