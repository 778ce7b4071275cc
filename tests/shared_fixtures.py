"""Fixtures shared by several test modules (a pytest plugin, see conftest.py): a fresh `memory://` root with a
tiny store writer, the smoke data half (built once per session, synchronously: modules that change stores copy
it, `copy_root`) and the chunk checksums of its clean Render."""

from __future__ import annotations

import shutil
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
def smoke_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store root with the smoke profile's data half (`MakeDataset`: assets, render, points, annotate,
    generated), built once per session, synchronously, in a fresh root. Read it in place; a test that writes
    stores works on a copy (`copy_root`). The assets store names its object folders in this root."""
    from tasks import MakeDataset

    root = tmp_path_factory.mktemp("smoke-data")
    assert build(MakeDataset(profile="smoke", store_root=str(root)))
    return root


def copy_root(root: Path, dst: Path) -> Path:
    """A copy of the store root `root` at `dst` (no lock files), for a test that builds more stores in it."""
    shutil.copytree(root, dst, ignore=shutil.ignore_patterns("*.lock"))
    return dst


@pytest.fixture(scope="session")
def clean(smoke_data: Path) -> dict[str, list]:
    """The reference: the chunk checksums of the smoke Render in `smoke_data` (synchronous, a fresh root)."""
    return chunk_checksums(stores.open_store("render", root=smoke_data))
