"""Store write/read throughput against plain zarr on the same arrays, and a no-op re-run of a cached DAG."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import zarr

import stores
from bench.common import best_of, best_of_pair, report
from stores.fspath import StorePath

REPO = Path(__file__).resolve().parent.parent


def _render_like(views: int = 32, size: int = 800, seed: int = 0) -> dict[str, np.ndarray]:
    """Arrays shaped and textured like a render store: smooth images with an object in the middle."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    mask = ((yy - 0.5) ** 2 + (xx - 0.5) ** 2) < 0.12
    rgb = np.empty((views, size, size, 3), np.uint8)
    depth = np.zeros((views, size, size), np.float32)
    seg = np.full((views, size, size), -1, np.int16)
    for v in range(views):
        base = (np.stack([yy, xx, 1 - yy], -1) * 200 + rng.integers(0, 40, size=(size, size, 3))).astype(np.uint8)
        rgb[v] = base
        depth[v][mask] = 1.5 + 0.2 * xx[mask] + 0.01 * v
        seg[v][mask] = (xx[mask] * 5).astype(np.int16)
    return {"rgb": rgb, "depth": depth, "link_seg": seg}


DIMS = {"rgb": ("view", "row", "col", "channel"), "depth": ("view", "row", "col"), "link_seg": ("view", "row", "col")}


def _plain_write(path: Path | str, arrays: dict[str, np.ndarray]) -> None:
    g = zarr.open_group(str(path), mode="w")
    for name, a in arrays.items():
        z = g.create_array(name, shape=a.shape, dtype=a.dtype, chunks=(1, *a.shape[1:]), dimension_names=DIMS[name])
        z[...] = a


def _plain_read(path: Path | str) -> int:
    g = zarr.open_group(str(path), mode="r")
    return sum(int(np.asarray(g[n][...]).nbytes) for n in ("rgb", "depth", "link_seg"))


def _store_write(root: StorePath, arrays: dict[str, np.ndarray], fp: str) -> None:
    with stores.StoreWriter("bench", fp, root) as w:
        for name, a in arrays.items():
            w.write(name, a, dims=DIMS[name], chunks=(1, *a.shape[1:]))
        w.commit(stage_version=1, code_digest="x", params={}, upstream={})


def _store_read(root: StorePath, fp: str, verify: str) -> int:
    s = stores.open_store("bench", fp, root, verify=verify)  # type: ignore[arg-type]
    return sum(int(s.read(n).nbytes) for n in ("rgb", "depth", "link_seg"))


def run() -> list[dict[str, Any]]:
    rows = []
    arrays = _render_like()
    nbytes = sum(a.nbytes for a in arrays.values())
    mb = nbytes / 1e6
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        counter = iter(range(1000))

        def plain_w() -> None:
            p = t / f"plain{next(counter)}.zarr"
            _plain_write(p, arrays)

        def store_w() -> None:
            _store_write(t / "root", arrays, f"fp{next(counter)}")

        tw_plain, tw_store = best_of_pair(plain_w, store_w)
        rows.append(report("store write throughput", mb / tw_store, "MB/s", f"plain zarr {mb / tw_plain:.0f} MB/s",
                           tw_plain / tw_store, ">= 0.9"))
        _plain_write(t / "plain_r.zarr", arrays)
        _store_write(t / "root", arrays, "readme")
        tr_plain, tr_store = best_of_pair(lambda: _plain_read(t / "plain_r.zarr"),
                                          lambda: _store_read(t / "root", "readme", "quick"))
        tr_full = best_of(lambda: _store_read(t / "root", "readme", "full"))
        rows.append(report("store read throughput (open quick)", mb / tr_store, "MB/s",
                           f"plain zarr {mb / tr_plain:.0f} MB/s", tr_plain / tr_store, ">= 0.9"))
        rows.append(report("store read throughput (open full checksum)", mb / tr_full, "MB/s",
                           f"plain zarr {mb / tr_plain:.0f} MB/s", tr_plain / tr_full))
    rows += memory_root(arrays)
    rows.append(noop_rerun())
    return rows


def memory_root(arrays: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """The same write and read on a `memory://` root (in-place commit, marker last) against plain zarr on the same
    in-memory filesystem: the cost of the store layer where rename is not atomic."""
    from stores.fspath import rmtree

    mb = sum(a.nbytes for a in arrays.values()) / 1e6
    base = f"memory:///bench-store-io-{os.getpid()}"
    root = stores.store_root(base)
    assert not isinstance(root, Path)

    def plain_w() -> None:
        rmtree(root / "plain.zarr")
        _plain_write(f"{base}/plain.zarr", arrays)

    def store_w() -> None:
        rmtree(root / "bench")
        _store_write(root, arrays, "mem")

    try:
        tw_plain, tw_store = best_of_pair(plain_w, store_w, repeats=3)
        tr_plain, tr_store = best_of_pair(lambda: _plain_read(f"{base}/plain.zarr"),
                                          lambda: _store_read(root, "mem", "quick"), repeats=3)
    finally:
        rmtree(root)
    return [report("store write, memory:// root", mb / tw_store, "MB/s", f"plain zarr there {mb / tw_plain:.0f} MB/s",
                   tw_plain / tw_store, ">= 0.9"),
            report("store read, memory:// root (open quick)", mb / tr_store, "MB/s",
                   f"plain zarr there {mb / tr_plain:.0f} MB/s", tr_plain / tr_store, ">= 0.9")]


def noop_rerun() -> dict[str, Any]:
    """Wall time of `luigi --module tasks RunBenchmark --profile smoke` when everything is cached."""
    tmp = Path(tempfile.mkdtemp())
    env = dict(os.environ, DISCO_STORE_ROOT=str(tmp / "stores"), DISCO_NO_LOG_FILE="1", DISCO_DASK_MODE="sync")
    cmd = [str(Path(sys.executable).parent / "luigi"), "--module", "tasks", "RunBenchmark", "--profile", "smoke"]
    try:
        first = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
        if first.returncode != 0:
            raise RuntimeError(f"building the smoke DAG failed:\n{first.stderr[-3000:]}")
        t_python = best_of(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True))
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, check=True)
        t_noop = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report("no-op re-run of the cached smoke DAG", t_noop, "s", f"bare python start {t_python:.2f} s",
                  t_noop / 2.0, "< 2 s, ratio to 2 s <= 1")
