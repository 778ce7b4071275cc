"""Fixtures shared by several test modules (a pytest plugin, see conftest.py): a fresh `memory://` root with a
tiny store writer, and the chunk checksums of a clean smoke Render (built once per session)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from pathlib import Path

import luigi
import numpy as np
import pytest
from store_helpers import chunk_checksums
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


def build(task: luigi.Task) -> bool:
    """Run `task` (and what it needs) with the local scheduler; True on success."""
    return bool(luigi.build([task], local_scheduler=True, log_level="CRITICAL"))


@pytest.fixture(scope="session")
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list]:
    """The reference: the chunk checksums of Render on the smoke profile, synchronous, in a fresh root."""
    from tasks import Render

    root = tmp_path_factory.mktemp("clean")
    assert build(Render(profile="smoke", store_root=str(root)))
    return chunk_checksums(stores.open_store("render", root=root))
