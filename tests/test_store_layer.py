"""The store layer on real files: atomic commit, crash safety, validation on open, notebook helpers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import stores
from schemas import SCHEMA_VERSION
from stores import StoreError, StoreWriter, layout


def _write_toy(root: Path, fp: str = "f00d", n: int = 6) -> Path:
    with StoreWriter("toy", fp, root) as w:
        w.write("x", np.arange(n * 1000, dtype=np.float32).reshape(n, 1000), dims=("view", "point"), chunks=(1, 1000))
        w.write("name", [f"obj{i}" for i in range(n)], dims=("view",))
        w.skip("obj_bad", "URDF failed to load")
        return w.commit(stage_version=1, code_digest="c0de", params={"n": n}, upstream={"up": "1234"}, seed=7,
                        n_objects=n)


def test_commit_roundtrip(store_root: Path) -> None:
    path = _write_toy(store_root)
    assert path == store_root / "toy" / "f00d.zarr"
    assert (store_root / "toy" / "latest").read_text().strip() == "f00d"
    s = stores.open("toy")
    assert s.meta.fingerprint == "f00d" and s.meta.seed == 7 and s.meta.upstream == {"up": "1234"}
    assert [sk.key for sk in s.meta.skipped] == ["obj_bad"]
    np.testing.assert_array_equal(s.read("x"), np.arange(6000, dtype=np.float32).reshape(6, 1000))
    assert list(s.read("name")) == [f"obj{i}" for i in range(6)]
    assert s["x"].metadata.dimension_names == ("view", "point")
    # read-only
    with pytest.raises(ValueError, match="read-only|read only|mode"):
        s["x"][0, 0] = 1.0
    # no temporaries left behind
    assert sorted(p.name for p in (store_root / "toy").iterdir()) == ["f00d.zarr", "latest"]
    assert not list((store_root / "toy").glob("*tmp*"))


def test_exception_inside_writer_leaves_nothing(store_root: Path) -> None:
    with pytest.raises(RuntimeError):
        with StoreWriter("toy", "beef", store_root) as w:
            w.write("x", np.zeros(10), dims=("i",))
            raise RuntimeError("boom")
    assert not (store_root / "toy" / "beef.zarr").exists()
    assert not list((store_root / "toy").glob("beef*"))


CRASHER = textwrap.dedent(
    """
    import os, sys, numpy as np
    sys.path.insert(0, {repo!r})
    from stores import StoreWriter
    w = StoreWriter("toy", "dead", {root!r}).__enter__()
    w.write("x", np.zeros((4, 100)), dims=("a", "b"))
    print("written", flush=True)
    import time; time.sleep(60)
    """
)


def test_killed_writer_leaves_no_store_and_next_run_cleans(store_root: Path) -> None:
    repo = str(Path(__file__).resolve().parent.parent)
    proc = subprocess.Popen([sys.executable, "-c", CRASHER.format(repo=repo, root=str(store_root))],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "written"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    tmps = list((store_root / "toy").glob("dead.zarr.tmp-*"))
    assert len(tmps) == 1, "the killed writer's temporary should still be there"
    assert not (store_root / "toy" / "dead.zarr").exists()
    with pytest.raises(StoreError, match="partial write exists"):
        stores.open_store("toy", "dead", store_root)
    removed = stores.clean_stale_temporaries(store_root, "toy")
    assert removed == tmps and not tmps[0].exists()


def test_live_writer_temporary_is_not_stale(store_root: Path) -> None:
    with StoreWriter("toy", "cafe", store_root) as w:
        w.write("x", np.zeros(3), dims=("i",))
        assert stores.clean_stale_temporaries(store_root, "toy") == []
        assert w.path.exists()


def test_old_foreign_temporary_is_stale(store_root: Path) -> None:
    d = store_root / "toy"
    d.mkdir(parents=True)
    old = d / "abcd.zarr.tmp-otherhost-123-deadbeef"
    old.mkdir()
    os.utime(old, (time.time() - 7 * 3600, time.time() - 7 * 3600))
    young = d / "abce.zarr.tmp-otherhost-124-deadbeef"
    young.mkdir()
    assert stores.clean_stale_temporaries(store_root, "toy") == [old]


# --- open rejects bad stores, each with its own message ------------------------------------------------------
def test_open_missing(store_root: Path) -> None:
    with pytest.raises(StoreError, match="no committed store for stage 'toy'") as e:
        stores.open("toy")
    assert "remedy: run " in str(e.value)  # what to run: the stage's task, where one is registered
    with pytest.raises(StoreError, match="store is missing") as e2:
        stores.open_store("toy", "0123", store_root)
    assert str(store_root / "toy" / "0123.zarr") in str(e2.value)


def test_open_without_marker(store_root: Path) -> None:
    path = _write_toy(store_root)
    (path / layout.MARKER).unlink()
    with pytest.raises(StoreError, match="no commit marker") as e:
        stores.open("toy")
    assert str(path) in str(e.value) and "make clean-stage STAGE=toy" in str(e.value)
    assert not stores.is_valid("toy", "f00d", store_root)


def _chunk(path: Path) -> Path:
    return path / "x" / "c" / "3" / "0"


def test_open_corrupt_chunk_same_size(store_root: Path) -> None:
    path = _write_toy(store_root)
    chunk = _chunk(path)
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(StoreError, match=r"corrupt chunk") as e:
        stores.open("toy")
    assert "x/c/3/0" in str(e.value) and "checksum" in str(e.value)
    # the cheap check (used by Luigi's complete()) does not hash, but the chunk's own zstd checksum refuses to decode
    s = stores.open_store("toy", verify="none")
    with pytest.raises(RuntimeError, match="checksum"):
        s["x"][3]


def test_open_truncated_chunk(store_root: Path) -> None:
    path = _write_toy(store_root)
    chunk = _chunk(path)
    chunk.write_bytes(chunk.read_bytes()[:-5])
    assert not stores.is_valid("toy", "f00d", store_root, verify="quick")
    with pytest.raises(StoreError, match="truncated or corrupt chunk"):
        stores.open("toy")


def test_open_old_schema_version(store_root: Path) -> None:
    path = _write_toy(store_root)
    doc = json.loads((path / "zarr.json").read_text())
    doc["attributes"]["disco"]["schema_version"] = SCHEMA_VERSION - 1
    (path / "zarr.json").write_text(json.dumps(doc))
    with pytest.raises(StoreError, match=f"schema version {SCHEMA_VERSION - 1}.*old store"):
        stores.open("toy", root=store_root)


def test_open_invalid_metadata(store_root: Path) -> None:
    path = _write_toy(store_root)
    doc = json.loads((path / "zarr.json").read_text())
    del doc["attributes"]["disco"]["fingerprint"]
    (path / "zarr.json").write_text(json.dumps(doc))
    with pytest.raises(StoreError, match="metadata is invalid"):
        stores.open("toy")


def test_broken_store_is_replaced_on_recommit(store_root: Path) -> None:
    path = _write_toy(store_root)
    (path / layout.MARKER).unlink()
    _write_toy(store_root)
    assert stores.open("toy").meta.n_objects == 6
    assert list((store_root / "toy").glob("f00d.zarr.broken-*"))


def test_notebook_helpers(store_root: Path) -> None:
    _write_toy(store_root)
    text = stores.summary("toy")
    assert "f00d" in text and "(view,point)" in text and "URDF failed to load" in text
    ds = stores.as_xarray("toy")
    assert ds["x"].dims == ("view", "point") and float(ds["x"][2, 5]) == 2005.0
    rows = stores.list()
    assert rows[0]["stage"] == "toy" and rows[0]["valid"] and rows[0]["latest"]
    import dask.array as da

    arr = da.from_zarr(str(store_root / "toy" / "f00d.zarr"), component="x")
    assert float(arr.sum().compute()) == float(np.arange(6000).sum())


def test_root_from_env_and_cfg(store_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert stores.store_root() == store_root
    monkeypatch.delenv("DISCO_STORE_ROOT")
    assert stores.store_root().name == "stores" and stores.store_root().parent.name == "artifacts"


def test_root_as_fsspec_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DISCO_STORE_ROOT", f"file://{tmp_path}/urlroot")
    assert stores.store_root() == tmp_path / "urlroot"
    _write_toy(stores.store_root())
    assert stores.open("toy").meta.n_objects == 6
    assert (tmp_path / "urlroot" / "toy" / "f00d.zarr" / ".committed").is_file()
    monkeypatch.setenv("DISCO_STORE_ROOT", "nosuchprotocol://bucket/prefix")
    with pytest.raises(ValueError, match="nosuchprotocol://bucket/prefix.*fsspec cannot open it"):
        stores.store_root()
