"""Issue 20, item 3: outputs go onto regular files atomically, through devices, never onto inputs.

Devices are reached through links in ``tmp_path`` (``tmp/null -> /dev/null``): a
writer that replaced what it was given would replace the link, never ``/dev``.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import threading
from pathlib import Path

import pytest

from hcmpc import _io

from .conftest import assert_clean, scalar_config

V0 = 409.8377281947


def _link(tmp_path: Path, name: str, target: str | Path) -> Path:
    link = tmp_path / name
    link.symlink_to(target)
    return link


def test_output_kind_of_each_file_type(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert _io.output_kind(fifo) == (_io.STREAM, fifo)
    assert _io.output_kind(_link(tmp_path, "null", "/dev/null"))[0] == _io.STREAM
    real = tmp_path / "results" / "run7.json"
    real.parent.mkdir()
    real.write_text("{}")
    assert _io.output_kind(_link(tmp_path, "latest.json", "results/run7.json")) == \
        (_io.ATOMIC, real)
    assert _io.output_kind(tmp_path / "new.json") == (_io.ATOMIC, tmp_path / "new.json")
    with pytest.raises(IsADirectoryError):
        _io.output_kind(tmp_path)
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(tmp_path / "sock"))
        with pytest.raises(OSError, match="not a regular file, a character device or a FIFO"):
            _io.output_kind(tmp_path / "sock")
    with pytest.raises(FileNotFoundError):  # no file is ever created in /dev
        _io.output_kind("/dev/hcmpc-no-such-device")


def test_link_to_dev_null_is_written_through(cli, tmp_path: Path) -> None:
    null = _link(tmp_path, "null", "/dev/null")
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(null))
    assert_clean(run, [0])
    assert null.is_symlink() and stat.S_ISCHR(os.stat(null).st_mode)
    assert run.err == ""


def test_fifo_receives_the_json_and_stays_a_fifo(cli, tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(fifo))
    reader.join(timeout=30)
    assert_clean(run, [0])
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert json.loads(got[0])["value_initial"] == pytest.approx(V0)


def test_dev_full_is_an_error_after_the_result(cli, tmp_path: Path) -> None:
    full = _link(tmp_path, "full", "/dev/full")
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(full))
    assert_clean(run, [1])
    assert "V_5^3(x0)               409.8377281947" in run.out
    assert full.is_symlink()
    assert run.err_lines == [(f"hcmpc: error: cannot write {str(full)!r}: No space left on device; "
                              "the result is printed on stdout only")]


def test_a_link_is_kept_and_its_target_replaced(cli, tmp_path: Path) -> None:
    results = tmp_path / "results"
    results.mkdir()
    (results / "run7.json").write_text("old")
    latest = _link(tmp_path, "latest.json", "results/run7.json")
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(latest))
    assert_clean(run, [0])
    assert latest.is_symlink() and os.readlink(latest) == "results/run7.json"
    assert json.loads((results / "run7.json").read_text())["steps"] == 5
    assert sorted(os.listdir(results)) == ["run7.json"]  # no temporary file left


def test_dangling_link_creates_its_target(cli, tmp_path: Path) -> None:
    latest = _link(tmp_path, "latest.json", "run8.json")
    run = cli("simulate", "scalar", "--steps", "5", "--out", str(latest))
    assert_clean(run, [0])
    assert latest.is_symlink() and json.loads((tmp_path / "run8.json").read_text())["steps"] == 5


def _refused(run, flag: str, what: str) -> None:
    assert_clean(run, [2])
    assert len(run.err_lines) == 1, run.err
    assert run.err_lines[0].startswith(f"hcmpc: error: {flag}: ") and what in run.err, run.err


def test_module_files_beside_the_config_are_refused(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path)
    model = tmp_path / "pendulum_model.py"
    model.write_text("x = 1\n")
    for name in ("pendulum_model.py", "new_module.py", "ext.cpython-311-x86_64-linux-gnu.so"):
        run = cli("simulate", str(cfg), "--steps", "3", "--out", str(tmp_path / name))
        _refused(run, "--out", "is a Python module file in")
        assert not (tmp_path / name).exists() or (tmp_path / name) == model
    assert model.read_text() == "x = 1\n"
    link = _link(tmp_path / "work", "m.json", model)  # a link onto the module: refused too
    _refused(cli("simulate", str(cfg), "--out", str(link)), "--out", "is a Python module file")


def test_code_dir_files_are_refused(cli, tmp_path: Path) -> None:
    code = tmp_path / "code"
    code.mkdir()
    (code / "helpers.py").write_text("y = 2\n")
    cfg = scalar_config(tmp_path)
    run = cli("--code-dir", str(code), "simulate", str(cfg), "--out", str(code / "helpers.py"))
    _refused(run, "--out", f"is a Python module file in {code.resolve()}")
    assert (code / "helpers.py").read_text() == "y = 2\n"


def test_invariant_and_sweep_outputs_onto_the_config_are_refused(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path)
    before = cfg.read_text()
    _refused(cli("invariant", str(cfg), "--within", "X2", "--out", str(cfg)), "--out",
             "is the config file")
    _refused(cli("invariant", str(cfg), "--within", "X2", "--plot", str(cfg)), "--plot",
             "is the config file")
    _refused(cli("sweep", str(cfg), "--N", "5", "--Ntilde", "3", "--plot", str(cfg)), "--plot",
             "is the config file")
    link = _link(tmp_path, "cfg-link.json", cfg)
    _refused(cli("simulate", str(cfg), "--out", str(link)), "--out", "is the config file")
    assert cfg.read_text() == before


def test_two_outputs_onto_one_file_are_refused(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path)
    same = str(tmp_path / "x.out")
    _refused(cli("simulate", str(cfg), "--out", same, "--plot", same), "--plot",
             "is also the --out output")
    _refused(cli("bench", "scalar", "--out", same, "--plot", same), "--plot",
             "is also the --out output")
    store = str(tmp_path / "rows.jsonl")
    _refused(cli("sweep", str(cfg), "--N", "5", "--Ntilde", "3", "--out", store, "--plot", store),
             "--plot", "is also the --out output")
    doc = str(tmp_path / "sweep.json")
    _refused(cli("sweep", str(cfg), "--N", "5", "--Ntilde", "3", "--out", doc, "--plot",
                 doc + ".rows.jsonl"), "--plot", "is also the --out (row store) output")
    assert not Path(same).exists() and not Path(store).exists()


def test_sweep_onto_a_device_keeps_no_store_beside_it(cli, tmp_path: Path) -> None:
    null = _link(tmp_path, "null", "/dev/null")
    run = cli("sweep", "scalar", "--N", "5", "--Ntilde", "3", "--no-certify", "--steps", "3",
              "--workers", "1", "--out", str(null))
    assert_clean(run, [0])
    assert "recommendation:" in run.out
    assert not (tmp_path / "null.rows.jsonl").exists() and null.is_symlink()


def test_a_new_file_in_dev_is_refused(cli, tmp_path: Path) -> None:
    link = _link(tmp_path, "out.json", "/dev/hcmpc-no-such-device")
    _refused(cli("simulate", "scalar", "--out", str(link)), "--out", "no such device or file")
    assert link.is_symlink() and not Path("/dev/hcmpc-no-such-device").exists()


def test_invariant_out_onto_dev_full_prints_the_result_first(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path)
    full = _link(tmp_path, "full.toml", "/dev/full")
    run = cli("invariant", str(cfg), "--within", "X2", "--out", str(full))
    assert_clean(run, [1])
    assert "[sets.X1]" in run.out
    assert run.err_lines == [(f"hcmpc: error: cannot write {str(full)!r}: No space left on "
                              "device; the result was printed above")]


def test_a_replaced_file_keeps_its_permissions(tmp_path: Path) -> None:
    target = tmp_path / "private.json"
    target.write_text("old")
    os.chmod(target, 0o600)
    link = _link(tmp_path, "link.json", target)
    _io.atomic_write_text(link, "new")
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o600


def test_a_folder_link_into_dev_is_seen(tmp_path: Path) -> None:
    dev = _link(tmp_path, "devdir", "/dev")
    assert _io.output_kind(dev / "null") == (_io.STREAM, dev / "null")
    with pytest.raises(FileNotFoundError):
        _io.output_kind(dev / "hcmpc-no-such-device")
