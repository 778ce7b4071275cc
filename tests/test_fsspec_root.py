"""Store roots on a non-local fsspec filesystem (`memory://`, `simremote://`): where rename is not atomic, stores are
written in place and the commit marker, written last, is the commit; the lease lock stands in for flock; object
folders are uploaded beside the store and mirrored to a local disk for SAPIEN. Writers killed or paused mid-write are
real processes on a `simremote://` root. The smoke data half on a `memory://` root writes the same chunk bytes as on a
plain path (the DAG tests import `tasks`; the others need only the store layer); the whole DAG on a `simremote://`
root is `test_stage_dag.test_run_benchmark_cli`."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import fsspec
import luigi
import numpy as np
import pytest
import sim_remote_fs
from shared_fixtures import _write
from store_helpers import chunk_checksums
from upath import UPath

import stores
from stores import StoreError, StoreWriter, layout
from stores.fspath import as_location, file_sizes, local_mirror, materialise, mtime, rmtree
from stores.locks import LeaseLock

TESTS = Path(__file__).resolve().parent

MEM = fsspec.filesystem("memory")


def test_a_non_local_location_is_a_upath(mem_root: UPath) -> None:
    assert str(mem_root).startswith("memory://") and mem_root.path.startswith("/disco-test-")
    assert as_location(str(mem_root)) == mem_root
    assert isinstance(as_location("file:///tmp/x"), Path) and isinstance(as_location("/tmp/x"), Path)
    d = mem_root / "a" / "b"
    assert d.name == "b" and d.parent == mem_root / "a" and d.with_name("c") == mem_root / "a" / "c"
    assert not d.exists()
    (d / "f.txt").write_text("hello")
    (d / "sub" / "g.bin").write_bytes(b"\0" * 10)
    assert d.is_dir() and (d / "f.txt").is_file() and not (d / "f.txt").is_dir()
    assert (d / "f.txt").read_text() == "hello" and (d / "f.txt").stat().st_size == 5
    assert abs(mtime(d / "f.txt") - time.time()) < 60
    assert [p.name for p in d.iterdir()] == ["f.txt", "sub"]
    assert [p.name for p in d.glob("*.txt")] == ["f.txt"]
    assert file_sizes(d) == {"f.txt": 5, "sub/g.bin": 10}
    assert (d / "sub" / "g.bin").relative_to(d).as_posix() == "sub/g.bin"
    with (d / "h").open("wb") as f:
        f.write(b"abc")
    assert (d / "h").read_bytes() == b"abc"
    (d / "h").unlink()
    (d / "h").unlink(missing_ok=True)
    with pytest.raises(FileNotFoundError):
        (d / "h").unlink()
    rmtree(d)
    assert not d.exists()
    rmtree(d)  # already gone: nothing happens


def test_commit_on_memory_root_marker_last(mem_root: UPath) -> None:
    _write(mem_root)
    s = stores.open("toy", root=mem_root)
    assert s.path == mem_root / "toy" / "f00d.zarr" and str(s.path).startswith("memory://")
    np.testing.assert_array_equal(s.read("x"), np.arange(400, dtype=np.float32).reshape(4, 100))
    assert layout.read_latest(mem_root, "toy") == "f00d"
    # written in place: no temporaries; the marker is the newest file of the store
    assert sorted(p.name for p in (mem_root / "toy").iterdir()) == ["f00d.zarr", "latest"]
    times = {p.relative_to(s.path).as_posix(): mtime(p) for p in s.path.rglob("*") if p.is_file()}
    marker_time = times.pop(layout.MARKER)
    assert times and all(t <= marker_time for t in times.values())
    assert stores.is_valid("toy", "f00d", mem_root)
    rows = stores.list(mem_root)
    assert [(r["stage"], r["fingerprint"], r["valid"]) for r in rows] == [("toy", "f00d", True)]
    # xarray reads it from the URL
    ds = stores.as_xarray("toy", root=mem_root)
    assert ds["x"].shape == (4, 100)


def test_interrupted_in_place_write_is_partial_then_replaced(mem_root: UPath) -> None:
    w = StoreWriter("toy", "beef", mem_root)
    w.__enter__()  # a writer that dies before commit (its process is gone: no __exit__)
    w.write("stale", np.ones(5), dims=("i",))
    assert (mem_root / "toy" / "beef.zarr").is_dir()
    with pytest.raises(StoreError, match="partial \\(no commit marker\\)") as err:
        stores.open_store("toy", "beef", mem_root)
    assert f"memory:/{mem_root.path}/toy/beef.zarr" in str(err.value) and "remedy: run " in str(err.value)
    assert not stores.is_valid("toy", "beef", mem_root)
    _write(mem_root, "beef")  # the next writer removes the partial write first
    s = stores.open_store("toy", "beef", mem_root)
    assert "stale" not in s and "x" in s


def test_exception_inside_in_place_writer_leaves_nothing(mem_root: UPath) -> None:
    with pytest.raises(RuntimeError):
        with StoreWriter("toy", "dead", mem_root) as w:
            w.write("x", np.zeros(10), dims=("i",))
            raise RuntimeError("boom")
    assert not (mem_root / "toy" / "dead.zarr").exists()


def test_rewriting_a_committed_store_keeps_the_old_one_aside(mem_root: UPath) -> None:
    _write(mem_root, "cafe", n=2)
    _write(mem_root, "cafe", n=3, extra="y")
    s = stores.open_store("toy", "cafe", mem_root)
    assert s.meta.n_objects == 3 and "y" in s
    assert [p.name for p in (mem_root / "toy").glob("cafe.zarr.replaced-*")]


def test_corrupt_and_truncated_chunks_on_memory_root(mem_root: UPath) -> None:
    _write(mem_root)
    chunk = mem_root / "toy" / "f00d.zarr" / "x" / "c" / "2" / "0"
    good = chunk.read_bytes()
    chunk.write_bytes(bytes([good[0] ^ 0xFF]) + good[1:])
    assert stores.is_valid("toy", "f00d", mem_root)  # same size: only the full check sees it
    with pytest.raises(StoreError, match="x/c/2/0 fails its checksum"):
        stores.open_store("toy", "f00d", mem_root, verify="full")
    chunk.write_bytes(good[:-3])
    with pytest.raises(StoreError, match="x/c/2/0 has .* bytes"):
        stores.open_store("toy", "f00d", mem_root, verify="quick")
    chunk.unlink()
    with pytest.raises(StoreError, match="x/c/2/0 is missing"):
        stores.open_store("toy", "f00d", mem_root, verify="quick")


def test_materialise_and_publish(mem_root: UPath, tmp_path: Path) -> None:
    src = tmp_path / "obj"
    (src / "textured_objs").mkdir(parents=True)
    (src / "mobility.urdf").write_text("<robot/>")
    (src / "textured_objs" / "a.obj").write_bytes(os.urandom(1000))
    location = f"{mem_root}/assets/fp.objects/obj"
    stores.fspath.publish(src, location)
    local = materialise(location)
    assert local == local_mirror(location) and local.is_relative_to(tmp_path / "local")
    assert file_sizes(local) == file_sizes(src)
    assert all((local / r).read_bytes() == (src / r).read_bytes() for r in file_sizes(src))
    assert materialise(str(src)) == src  # a local location is used in place
    with pytest.raises(FileNotFoundError, match="does not exist"):
        materialise(f"{mem_root}/assets/fp.objects/missing")


def _build(task: luigi.Task) -> bool:
    return bool(luigi.build([task], local_scheduler=True, log_level="CRITICAL"))


STAGES = ("assets", "render", "points", "annotate", "generated")


def test_smoke_data_half_on_memory_root_matches_plain_root(smoke_data: Path, mem_root: UPath,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The smoke data half on a `memory://` root writes the chunk bytes of the plain-path run (`smoke_data`). The
    trained half on a non-local root: `test_stage_dag.test_run_benchmark_cli` runs the whole DAG on a
    `simremote://` root."""
    from tasks import MakeDataset, parallel

    plain = smoke_data
    # LocalCluster mode asked for, but a memory:// root is visible to this process only: no cluster is started
    parallel.reset_client()
    monkeypatch.setenv("DISCO_DASK_MODE", "local")
    try:
        assert _build(MakeDataset(profile="smoke", store_root=str(mem_root)))
        assert parallel._CLIENT is None
    finally:
        parallel.reset_client()
    for stage in STAGES:
        a = stores.open_store(stage, root=plain)
        b = stores.open_store(stage, root=mem_root)
        assert a.fingerprint == b.fingerprint, stage
        assert chunk_checksums(a) == chunk_checksums(b), stage
        assert not b.meta.skipped
    # no lock files, work areas or temporaries left on the root
    leftovers = [k for k in MEM.find(mem_root.path) if k.endswith(".lock") or ".tmp-" in k or ".work" in k]
    assert leftovers == []
    # object folders live in the store root; a machine without the local mirror downloads them on first use
    assets = stores.open_store("assets", root=mem_root)
    paths = [str(p) for p in assets.read("path")]
    assert all(p.startswith(f"{mem_root}/assets/") for p in paths)
    plain_paths = [Path(str(p)) for p in stores.open_store("assets", root=plain).read("path")]
    mirror = local_mirror(mem_root)
    shutil.rmtree(mirror)
    for loc, ref in zip(paths[:3], plain_paths[:3], strict=True):
        local = materialise(loc)
        assert local.is_relative_to(mirror)
        assert {r: (local / r).read_bytes() for r in file_sizes(local)} == \
            {r: (ref / r).read_bytes() for r in file_sizes(ref)}
    # a second run finds everything committed and rewrites nothing
    created = {s: stores.open_store(s, root=mem_root, verify="none").meta.created_at for s in STAGES}
    assert _build(MakeDataset(profile="smoke", store_root=str(mem_root)))
    assert {s: stores.open_store(s, root=mem_root, verify="none").meta.created_at for s in STAGES} == created


# -- the lease lock ------------------------------------------------------------------------------------------------
def test_dask_workers_share_a_non_local_root(smoke_data: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """LocalCluster workers on a root fsspec calls non-local (`simremote://`, see sim_remote_fs): the stores are
    committed in place under the lease lock, workers open upstream stores by URL, and a worker without the object
    folders downloads them from the root. Same chunk bytes as the synchronous run on a plain path."""
    from tasks import GenerateAssets, MakeDataset, parallel

    sim_remote_fs.register()
    plain = smoke_data
    root = stores.store_root(f"simremote://{tmp_path}/remote")
    assert isinstance(root, UPath) and not isinstance(root, Path)
    worker_local, driver_local = tmp_path / "worker-local", tmp_path / "driver-local"
    parallel.reset_client()
    monkeypatch.setenv("DISCO_DASK_MODE", "local")
    monkeypatch.setenv("DISCO_DASK_WORKERS", "2")
    monkeypatch.setenv("DISCO_LOCAL_DIR", str(worker_local))  # inherited by the worker processes
    try:
        client = parallel.get_client()
        client.run(sim_remote_fs.register)
        monkeypatch.setenv("DISCO_LOCAL_DIR", str(driver_local))  # the driver's work areas go elsewhere
        assert _build(GenerateAssets(profile="smoke", store_root=str(root)))
        generated = local_mirror(root / "assets").relative_to(driver_local)
        assert (worker_local / generated).is_dir()  # the workers generated the folders, then uploaded them
        shutil.rmtree(worker_local)  # ... and now forget them: Render must fetch them from the root
        assert _build(MakeDataset(profile="smoke", store_root=str(root)))
    finally:
        parallel.reset_client()
    fetched = [p for p in (worker_local / generated).glob("*.objects/*") if p.is_dir()]
    assert len(fetched) == 36
    for stage in STAGES:
        a, b = stores.open_store(stage, root=plain), stores.open_store(stage, root=root)
        assert a.fingerprint == b.fingerprint and chunk_checksums(a) == chunk_checksums(b), stage
    remote = tmp_path / "remote"
    assert not [p for p in remote.rglob("*") if p.name.endswith(".lock") or ".tmp-" in p.name]
    assert not list(remote.rglob("*.work"))


def test_two_concurrent_runs_on_a_non_local_root(clean: dict, tmp_path: Path) -> None:
    """Two Luigi processes build the same Render at once on a `simremote://` root: the lease lock makes one wait,
    it then finds the store committed; one store, the bytes of a plain-path run (`clean`)."""
    root = f"simremote://{tmp_path}/remote"
    env = dict(os.environ, DISCO_STORE_ROOT=root, DISCO_DASK_MODE="sync", DISCO_NO_LOG_FILE="1",
               DISCO_LOCAL_DIR=str(tmp_path / "local"),
               PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-c", sim_remote_fs.LUIGI_RUN, "--module", "tasks", "Render", "--profile", "smoke",
           "--no-lock"]
    repo = Path(__file__).resolve().parent.parent
    runs = [subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            for _ in range(2)]
    outs = [p.communicate(timeout=600)[1].decode() for p in runs]
    assert [p.returncode for p in runs] == [0, 0], outs
    assert any("being built by another run" in o or "committed by a concurrent run" in o for o in outs), outs
    sim_remote_fs.register()
    remote = stores.store_root(root)
    assert len(list((tmp_path / "remote" / "render").glob("*.zarr"))) == 1
    assert chunk_checksums(stores.open_store("render", root=remote)) == clean


def test_clean_tmp_removes_abandoned_partial_writes_only(mem_root: UPath) -> None:
    from tasks.store_cli import main as cli

    _write(mem_root, "done")
    for fp in ("crashed", "running"):
        w = StoreWriter("toy", fp, mem_root)
        w.__enter__()  # a partial in-place write whose writer is gone (no __exit__)
        w.write("x", np.ones(3), dims=("i",))
    with LeaseLock(mem_root / "toy" / "running.lock"):  # a live run holds this one
        assert cli(["--root", str(mem_root), "clean-tmp"]) == 0
        names = sorted(p.name for p in (mem_root / "toy").glob("*.zarr"))
    assert names == ["done.zarr", "running.zarr"]
    assert cli(["--root", str(mem_root), "clean-tmp"]) == 0  # its lock released: now it is abandoned too
    assert sorted(p.name for p in (mem_root / "toy").glob("*.zarr")) == ["done.zarr"]
    assert stores.is_valid("toy", "done", mem_root)


def test_failed_rebuild_restores_the_previous_store(mem_root: UPath) -> None:
    _write(mem_root, "cafe", n=2)
    with pytest.raises(RuntimeError, match="boom"):
        with StoreWriter("toy", "cafe", mem_root) as w:
            w.write("x", np.zeros(3), dims=("i",))
            raise RuntimeError("boom")
    s = stores.open_store("toy", "cafe", mem_root)
    assert s.meta.n_objects == 2 and s.read("x").shape == (2, 100)
    assert not list((mem_root / "toy").glob("cafe.zarr.replaced-*"))
