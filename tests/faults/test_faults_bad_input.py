"""Issue 20, item 6: bad input is exit 2 with one line, never an internal error or a hang."""

from __future__ import annotations

import http.server
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hcmpc.config import _toml
from hcmpc.sets import Box, Polytope, polytope_contains
from hcmpc.execution import scheduler as runner

from .conftest import SCALAR, assert_clean, scalar_config


def _one_error(run, head: str) -> None:
    assert_clean(run, [2])
    assert len(run.err_lines) == 1, run.err
    assert run.err_lines[0].startswith(f"hcmpc: error: {head}"), run.err
    assert "internal error" not in run.err


def test_toml_nested_2000_deep(cli, tmp_path: Path) -> None:
    deep = tmp_path / "deep.toml"
    deep.write_text('[model]\nkind = "linear"\nA = ' + "[" * 2000 + "]" * 2000 + "\n")
    _one_error(cli("simulate", str(deep)), "config: ")
    assert "nested too deeply" in cli("simulate", str(deep)).err


def test_toml_nested_deeper_than_the_limit_but_parsable(cli, tmp_path: Path) -> None:
    depth = _toml.MAX_NESTING + 5  # tomllib reads it; the check refuses it before any copy
    deep = scalar_config(tmp_path, f"\n[extra]\nx = {'[' * depth}1{']' * depth}\n")
    run = cli("simulate", str(deep))
    _one_error(run, "config: ")
    assert f"nested more than {_toml.MAX_NESTING} levels deep" in run.err


def test_config_read_is_bounded(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_toml, "MAX_CONFIG_BYTES", 4096)
    big = scalar_config(tmp_path, "\n" + "# padding\n" * 1000)
    _one_error(cli("simulate", str(big)), "config: ")
    run = cli("simulate", "/dev/zero")  # never ends without the bound
    _one_error(run, "config: ")
    assert "/dev/zero is larger than" in run.err


def test_sigma_that_underflows(cli) -> None:
    run = cli("certify", "scalar", "--steps", "5", "--sigma", "1e-300,1e-300,1e-300,1e-300")
    _one_error(run, "--sigma[0]: decay rate 1e-300 is too small")


def test_invariant_of_an_unbounded_set(cli, tmp_path: Path) -> None:
    cfg = scalar_config(tmp_path, '\n[sets.X3]\nkind = "polytope"\nH = [[1.0]]\nh = [5.0]\n')
    _one_error(cli("invariant", str(cfg), "--within", "X3"), "--within: ")


def test_box_in_box_needs_no_lp(monkeypatch: pytest.MonkeyPatch) -> None:
    import scipy.optimize

    def no_lp(*args, **kwargs):
        raise AssertionError("an LP was solved for a box")

    monkeypatch.setattr(scipy.optimize, "linprog", no_lp)
    n = 300
    assert polytope_contains(Box(-np.ones(n), np.ones(n)), Box(-2 * np.ones(n), 2 * np.ones(n)))
    ok, why = polytope_contains(Box([-1.0, -1.0], [3.0, 1.0]), Box([-2.0, -2.0], [2.0, 2.0]))
    assert not ok and why == ("row 0 of the outer set ([1.0, 0.0] x <= 2.0) reaches 3 on the "
                              "inner set")
    ok, why = polytope_contains(Box([-1.0, -np.inf], [1.0, 1.0]), Box([-2.0, -2.0], [2.0, 2.0]))
    assert not ok and "unbounded along row 3" in why
    assert polytope_contains(Box([-1.0, -np.inf], [1.0, 1.0]), Box([-2.0, -np.inf], [2.0, 2.0]))[0]
    ok, why = polytope_contains(Box([-1.0, -1.0], [1.0, 1.0]), Polytope([[1.0, 1.0]], [1.5]))
    assert not ok and "reaches 2 on the inner set" in why


def test_box_in_polytope_agrees_with_the_lp() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        H, h = rng.normal(size=(6, 3)), rng.uniform(1.0, 3.0, size=6)
        inner = Box(-rng.uniform(0.1, 1.0, 3), rng.uniform(0.1, 1.0, 3))
        as_polytope = Polytope(np.vstack([np.eye(3), -np.eye(3)]),
                               np.concatenate([inner.upper, -inner.lower]))
        assert polytope_contains(inner, Polytope(H, h)) == \
            polytope_contains(as_polytope, Polytope(H, h))


@pytest.fixture
def short_connect(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1)


@pytest.fixture
def http_server() -> Iterator[str]:
    server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture
def chatty_server() -> Iterator[str]:
    """Answers every connection at once with an HTTP error (Dask read a 3 EiB frame length)."""
    sock = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            with conn:
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

    threading.Thread(target=serve, daemon=True).start()
    yield f"tcp://127.0.0.1:{sock.getsockname()[1]}"
    sock.close()


def _sweep(cli, tmp_path: Path, scheduler: str):
    cfg = tmp_path / "s.toml"
    cfg.write_text(SCALAR)
    start = time.monotonic()
    run = cli("sweep", str(cfg), "--N", "5", "--Ntilde", "3", "--no-certify", "--steps", "3",
              "--scheduler", scheduler)
    return run, time.monotonic() - start


def test_http_server_as_scheduler(cli, tmp_path: Path, short_connect, http_server) -> None:
    run, took = _sweep(cli, tmp_path, http_server)
    _one_error(run, "--scheduler: cannot connect to the Dask scheduler")
    assert "no answer within 1 s" in run.err and took < 20


def test_garbage_answer_as_scheduler(cli, tmp_path: Path, short_connect, chatty_server) -> None:
    run, _ = _sweep(cli, tmp_path, chatty_server)
    _one_error(run, "--scheduler: ")
    assert "does not answer as a Dask scheduler" in run.err


def test_garbage_scheduler_file(cli, tmp_path: Path, short_connect) -> None:
    for text in ("not json at all", '{"no": "address"}', '["tcp://x:1"]'):
        path = tmp_path / "scheduler.json"
        path.write_text(text)
        run, _ = _sweep(cli, tmp_path, str(path))
        _one_error(run, "--scheduler: ")
        assert "is not a Dask scheduler file" in run.err
