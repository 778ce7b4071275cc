"""Scale-out and faults on the real Render stage (smoke profile): three ways of running per-object work give the
same bytes, and killed workers, a full disk, a corrupt upstream chunk and two concurrent runs lose nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import luigi
import pytest
from store_helpers import chunk_checksums

import stores
from tasks import Render, SamplePoints, parallel

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _build(task: luigi.Task) -> bool:
    return bool(luigi.build([task], local_scheduler=True, log_level="CRITICAL"))


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list]:
    """The reference: Render on the smoke profile, synchronous, fresh root."""
    root = tmp_path_factory.mktemp("clean")
    assert _build(Render(profile="smoke", store_root=str(root)))
    return chunk_checksums(stores.open_store("render", root=root))


@pytest.fixture()
def dask_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[pytest.MonkeyPatch]:
    parallel.reset_client()
    yield monkeypatch
    parallel.reset_client()


def test_local_cluster_gives_the_same_bytes(clean: dict, tmp_path: Path, dask_env: pytest.MonkeyPatch) -> None:
    dask_env.setenv("DISCO_DASK_MODE", "local")
    dask_env.setenv("DISCO_DASK_WORKERS", "2")
    assert _build(Render(profile="smoke", store_root=str(tmp_path)))
    assert chunk_checksums(stores.open_store("render", root=tmp_path)) == clean


def test_existing_cluster_gives_the_same_bytes(clean: dict, tmp_path: Path, dask_env: pytest.MonkeyPatch) -> None:
    """A scheduler and a worker started as separate processes, found through DISCO_DASK_ADDRESS."""
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DISCO_NO_LOG_FILE="1")
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, start_new_session=True))
        dask_env.setenv("DISCO_DASK_ADDRESS", address)
        dask_env.setenv("DISCO_DASK_MODE", "distributed")
        client = parallel.get_client()
        client.wait_for_workers(1, timeout=60)
        assert parallel.dask_mode() == "distributed"
        assert _build(Render(profile="smoke", store_root=str(tmp_path / "stores")))
        assert chunk_checksums(stores.open_store("render", root=tmp_path / "stores")) == clean
    finally:
        parallel.reset_client()
        for p in procs:
            os.killpg(p.pid, signal.SIGTERM)
            p.wait(timeout=30)


def test_killed_worker_is_retried(clean: dict, tmp_path: Path, dask_env: pytest.MonkeyPatch) -> None:
    marker = tmp_path / "killed-once"
    dask_env.setenv("DISCO_DASK_MODE", "local")
    dask_env.setenv("DISCO_DASK_WORKERS", "2")
    dask_env.setenv(parallel.FAULT_ENV, str(marker))
    assert _build(Render(profile="smoke", store_root=str(tmp_path / "stores")))
    assert marker.exists(), "a worker was really killed"
    assert chunk_checksums(stores.open_store("render", root=tmp_path / "stores")) == clean


@pytest.fixture()
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=6m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip()})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_disk_full_is_a_clear_error_and_resumes(clean: dict, small_disk: Path) -> None:
    from tasks import GenerateAssets

    assert _build(GenerateAssets(profile="smoke", store_root=str(small_disk)))
    task = Render(profile="smoke", store_root=str(small_disk))
    with pytest.raises(stores.StoreError, match="no space left on the device") as err:
        task.run()
    assert "free space" in str(err.value)
    assert not list((small_disk / "render").glob("*.zarr")), "no half store"
    assert not list((small_disk / "render").glob("*.tmp-*")), "the temporary was removed"
    subprocess.run(["mount", "-o", "remount,size=200m", str(small_disk)], check=True)
    assert _build(Render(profile="smoke", store_root=str(small_disk)))
    assert chunk_checksums(stores.open_store("render", root=small_disk)) == clean


def test_corrupt_upstream_chunk_stops_downstream(tmp_path: Path) -> None:
    assert _build(Render(profile="smoke", store_root=str(tmp_path)))
    store = stores.open_store("render", root=tmp_path)
    chunk = store.path / "depth" / "c" / "3" / "0" / "0"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x55
    chunk.write_bytes(bytes(data))
    assert not _build(SamplePoints(profile="smoke", store_root=str(tmp_path)))
    assert not (tmp_path / "points").exists() or not list((tmp_path / "points").glob("*.zarr"))
    with pytest.raises(stores.StoreError, match="depth/c/3/0/0 fails its checksum"):
        stores.open_store("render", root=tmp_path)


def test_two_concurrent_runs_share_one_store(clean: dict, tmp_path: Path) -> None:
    """`--no-lock` lifts Luigi's own one-identical-command-per-machine lock (it would answer the second run with exit
    code 10, already running), so both really run at once; the stage lock makes one wait for the other."""
    env = dict(os.environ, DISCO_STORE_ROOT=str(tmp_path), DISCO_DASK_MODE="sync", DISCO_NO_LOG_FILE="1")
    cmd = [str(BIN / "luigi"), "--module", "tasks", "Render", "--profile", "smoke", "--no-lock"]
    runs = [subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            for _ in range(2)]
    outs = [p.communicate(timeout=600)[1].decode() for p in runs]
    assert [p.returncode for p in runs] == [0, 0], outs
    assert len(list((tmp_path / "render").glob("*.zarr"))) == 1
    assert not list((tmp_path / "render").glob("*.tmp-*"))
    assert chunk_checksums(stores.open_store("render", root=tmp_path)) == clean
    assert any("committed by a concurrent run" in o or "being built by another run" in o for o in outs), \
        "one run waited for the other"
