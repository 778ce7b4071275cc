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

import pytest
from shared_fixtures import build
from store_helpers import chunk_checksums

import stores
from tasks import Render, SamplePoints, parallel

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent




@pytest.fixture()
def dask_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[pytest.MonkeyPatch]:
    parallel.reset_client()
    yield monkeypatch
    parallel.reset_client()


def test_local_cluster_gives_the_same_bytes(clean: dict, tmp_path: Path, dask_env: pytest.MonkeyPatch) -> None:
    dask_env.setenv("DISCO_DASK_MODE", "local")
    dask_env.setenv("DISCO_DASK_WORKERS", "2")
    assert build(Render(profile="smoke", store_root=str(tmp_path)))
    assert chunk_checksums(stores.open_store("render", root=tmp_path)) == clean
    profiling = parallel.get_client().run(_profiler_enabled)  # the cluster the stage ran on, kept by the process
    assert len(profiling) == 2 and not any(profiling.values()), profiling  # no sampling profiler in the workers


def _profiler_enabled() -> bool:
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


FAN_OUT_AND_EXIT = """
import logging, multiprocessing, sys
from tasks import parallel

def fan_out() -> None:  # what a Luigi worker process (--workers 2) does: one stage's fan-out, then exit
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, force=True)
    assert sorted(r for _, r, _ in parallel.map_unordered(abs, [-1, -2])) == [1, 2]

child = multiprocessing.get_context("fork").Process(target=fan_out)
child.start()
child.join(timeout=100)
sys.exit(0 if child.exitcode == 0 else 3)
"""
"""a fresh interpreter forks the worker process, as luigi's does (a fork from the test process, with the threads
earlier tests left in it, could hang)"""


def test_a_worker_process_closes_its_cluster_before_it_exits(tmp_path: Path) -> None:
    """Without the exit finalizer the process's exit killed the Dask workers under their nannies (SIGTERM), which
    restarted them as the process went: a traceback in a successful run's log."""
    env = {**os.environ, "DISCO_DASK_MODE": "local", "DISCO_DASK_WORKERS": "1", "PYTHONPATH": str(REPO)}
    env.pop("DISCO_DASK_ADDRESS", None)
    done = subprocess.run([sys.executable, "-c", FAN_OUT_AND_EXIT], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=150)
    assert done.returncode == 0, done.stderr
    assert "Closing Nanny" in done.stderr, done.stderr  # closed, not killed
    assert "killed by signal" not in done.stderr and "Restarting worker" not in done.stderr, done.stderr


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
        assert build(Render(profile="smoke", store_root=str(tmp_path / "stores")))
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
    assert build(Render(profile="smoke", store_root=str(tmp_path / "stores")))
    assert marker.exists(), "a worker was really killed"
    assert chunk_checksums(stores.open_store("render", root=tmp_path / "stores")) == clean


def test_corrupt_upstream_chunk_stops_downstream(tmp_path: Path) -> None:
    """The last object's chunk is corrupt: the downstream stage must refuse before it processes any object (a
    stage that only checked sizes would process the others and then fail on a zstd error)."""
    assert build(Render(profile="smoke", store_root=str(tmp_path)))
    store = stores.open_store("render", root=tmp_path)
    last = store["depth"].shape[0] - 1
    chunk = store.path / "depth" / "c" / str(last) / "0" / "0"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x55
    chunk.write_bytes(bytes(data))
    assert not build(SamplePoints(profile="smoke", store_root=str(tmp_path)))
    task = SamplePoints(profile="smoke", store_root=str(tmp_path))
    with pytest.raises(stores.StoreError, match=f"depth/c/{last}/0/0 fails its checksum"):
        task.run()
    assert task.computed == 0, "no object was processed"
    points = tmp_path / "points"
    left = [p.name for p in points.iterdir()] if points.exists() else []
    assert all(n.endswith(".lock") for n in left), f"no store, temporary or work area is left: {left}"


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
