"""Every execution test uses a private, empty cache (``HCMPC_CACHE_DIR``): its own store key."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcmpc.execution import digests


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("HCMPC_CACHE_DIR", str(path))
    digests.forget_keys()
    yield path
    digests.forget_keys()
