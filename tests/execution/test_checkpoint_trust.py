"""An edited checkpoint never changes a certificate (issue 30, item 2).

The "0.5 edit" of the issue: two bounds of a finished checkpoint set to 0.5 with a null
witness (``alpha_rdp`` and ``alpha_implicit`` would read 0.5 certified; the true values are
negative). Whether the digest is left stale, forged without the key, or even re-signed with
the key, ``certify --resume`` computes those units again and reports what a fresh run does.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
from pathlib import Path

import pytest

from hcmpc.certificates.bounds import units
from hcmpc.cli.main import main
from hcmpc.execution import digests

ARGS = ["certify", "mass_spring_damper", "--mode", "a-priori", "--N", "3", "--Ntilde", "2",
        "--steps", "1", "--json"]


def _certify(capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, dict, str]:
    code = main([*ARGS, *extra])
    out, err = capsys.readouterr()
    report = json.loads(out) if out.strip() else {}
    return code, {k: (c["value"], c["status"]) for k, c in
                  report.get("certificates", {}).items()}, err


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _write(path: Path, items: list[dict]) -> None:
    path.write_text("".join(json.dumps(i, separators=(",", ":")) + "\n" for i in items))


def _edit_half(items: list[dict]) -> list[str]:
    """Set implicit_alpha's sup and rdp's inf to 0.5 with no witness; the keys edited."""
    edited = []
    for item in items:
        for name, direction in (("implicit_alpha", "sup"), ("rdp", "inf")):
            side = item.get("sides", {}).get(name, {}).get(direction)
            if side is not None:
                item["sides"][name][direction] = [0.5, 0.5, None, True, side[4]]
                edited.append(item["key"])
    return edited


def _run(items: list[dict]) -> str:
    return next(i["run"] for i in items if "key" not in i)


@pytest.fixture
def fresh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[Path, dict]:
    ckpt = tmp_path / "run.ckpt"
    code, certs, _ = _certify(capsys, "--checkpoint", str(ckpt))
    assert code == 0
    assert certs["alpha_implicit"][0] < 0 and certs["alpha_rdp"][0] < 0
    return ckpt, certs


def _forge(item: dict, run: str, key: bytes) -> None:
    body = {k: v for k, v in item.items() if k != "mac"}
    msg = json.dumps([run, body], sort_keys=True, separators=(",", ":")).encode()
    item["mac"] = hmac.new(key, msg, hashlib.sha256).hexdigest()


@pytest.mark.parametrize("mac", ["stale", "forged without the key", "re-signed with the key"])
def test_the_half_edit_is_detected_and_computed_again(
        mac: str, fresh: tuple[Path, dict], capsys: pytest.CaptureFixture[str],
        count_units) -> None:
    ckpt, certs = fresh
    items = _lines(ckpt)
    edited = _edit_half(items)
    assert len(edited) == 2
    for item in items:
        if item.get("key") in edited and mac != "stale":
            key = digests.store_key() if mac == "re-signed with the key" else os.urandom(32)
            _forge(item, _run(items), key)
    _write(ckpt, items)
    ran = count_units()
    code, again, err = _certify(capsys, "--checkpoint", str(ckpt))  # resumes by default
    assert code == 0
    assert again == certs  # the edit changed nothing: alpha_* are not 0.5 certified
    assert sorted(ran) == sorted(edited)  # exactly the edited units computed again
    why = "without a witness state" if mac == "re-signed with the key" else "keyed digest"
    assert why in err and "computed again" in err, err


def test_a_proven_bound_at_the_origin_is_computed_again(
        fresh: tuple[Path, dict], capsys: pytest.CaptureFixture[str],
        count_units) -> None:
    ckpt, certs = fresh
    items = _lines(ckpt)
    edited = _edit_half(items)
    for item in items:
        if item.get("key") in edited:
            for by in item["sides"].values():
                for side in by.values():
                    side[2] = [0.0, 0.0]
            _forge(item, _run(items), digests.store_key())
    _write(ckpt, items)
    ran = count_units()
    code, again, _ = _certify(capsys, "--checkpoint", str(ckpt))
    assert (code, again, sorted(ran)) == (0, certs, sorted(edited))


@pytest.mark.parametrize("how", ["missing", "readable by others", "a directory", "garbage",
                                 "no usable cache folder"])
def test_without_a_trusted_key_no_record_is_reused(
        how: str, fresh: tuple[Path, dict], capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, count_units) -> None:
    ckpt, certs = fresh
    n_units = sum("key" in i for i in _lines(ckpt))
    path = digests.key_path()
    if how == "no usable cache folder":
        (tmp_path / "a-file").write_text("")
        monkeypatch.setenv("HCMPC_CACHE_DIR", str(tmp_path / "a-file"))
    elif how == "missing":
        path.unlink()
    elif how == "readable by others":
        path.chmod(0o644)
    elif how == "a directory":
        path.unlink()
        path.mkdir()
    else:
        path.write_text("not a key")
    digests.forget_keys()
    ran = count_units()
    code, again, err = _certify(capsys, "--checkpoint", str(ckpt))
    assert (code, again) == (0, certs)
    assert len(ran) == n_units  # nothing trusted: every unit computed again
    if how != "missing":
        assert "the key of hcmpc's stores" in err, err


def test_the_key_is_private(fresh: tuple[Path, dict]) -> None:
    path = digests.key_path()
    assert path.stat().st_mode & 0o777 == 0o600
    assert path.parent.stat().st_mode & 0o777 == 0o700
    assert digests.key_problem(path) is None


@pytest.mark.parametrize("garbage", [
    '{"key":"g0p0","status":"done","sides":{"a":{"b":[1]}}}',
    '{"key":"g0p0","status":"done","cells":-1,"sides":5}',
    '{"key":"g0p0","status":"done","sides":{"implicit_omega":{"inf":[NaN,1,null,true,1]}}}',
    '[1, 2, 3]',
    '\x00\x01 not json',
])
def test_a_garbage_record_is_computed_again_with_a_message(
        garbage: str, fresh: tuple[Path, dict], capsys: pytest.CaptureFixture[str]) -> None:
    ckpt, certs = fresh
    ckpt.write_text(ckpt.read_text() + garbage + "\n")
    code, again, err = _certify(capsys, "--checkpoint", str(ckpt))
    assert (code, again) == (0, certs)
    assert "Traceback" not in err and "internal error" not in err.lower()


def test_a_garbage_file_is_refused_with_a_clear_message(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = tmp_path / "garbage.ckpt"
    ckpt.write_bytes(b"\xff\xfe garbage \x00\n{]\n")
    code, _, err = _certify(capsys, "--checkpoint", str(ckpt))
    assert code == 2 and "checkpoint" in err and "Traceback" not in err, err
    assert ckpt.read_bytes() == b"\xff\xfe garbage \x00\n{]\n"  # never written onto


def test_an_unproven_unbounded_side_is_reused_a_proven_one_never() -> None:
    """units.py writes an unbounded side as "inf"; unproven it certifies nothing and is kept."""
    from types import SimpleNamespace

    from hcmpc.certificates.evidence.checkpoint import UnitRecordCheck

    check = UnitRecordCheck.__new__(UnitRecordCheck)
    check.ctx = SimpleNamespace(problem=SimpleNamespace(nx=2))
    assert check._side(0, "rdp", "inf", ["-inf", "-inf", None, False, 7]) is None
    assert check._side(0, "rdp", "inf", ["-inf", 0.1, None, True, 7]) == \
        "a bound is not a finite number"
    assert check._side(0, "rdp", "inf", ["nan", 0.1, None, False, 7]) == \
        "a bound is not a finite number"
    assert check._side(0, "rdp", "inf", [float("nan"), 0.1, None, False, 7]) == \
        "a bound is not a finite number"
