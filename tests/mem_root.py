"""Shared by the fsspec-root tests: a fresh `memory://` root and a tiny store writer."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from upath import UPath

import stores
from stores import StoreWriter
from stores.fspath import rmtree


@pytest.fixture()
def mem_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[UPath]:
    """A fresh `memory://` store root (removed afterwards) and a private local mirror directory."""
    monkeypatch.setenv("DISCO_LOCAL_DIR", str(tmp_path / "local"))
    name = f"/disco-test-{uuid.uuid4().hex[:8]}"
    root = stores.store_root(f"memory://{name}")
    assert isinstance(root, UPath) and not isinstance(root, Path)
    yield root
    rmtree(root)


def _write(root: UPath, fp: str = "f00d", n: int = 4, extra: str | None = None) -> None:
    with StoreWriter("toy", fp, root) as w:
        w.write("x", np.arange(n * 100, dtype=np.float32).reshape(n, 100), dims=("view", "point"), chunks=(1, 100))
        if extra:
            w.write(extra, np.zeros(3), dims=("i",))
        w.commit(stage_version=1, code_digest="c0de", params={"n": n}, upstream={}, seed=1, n_objects=n)
