"""Dask scale-out on this machine: render and sample throughput with 1, 2 and 4 worker processes (scaling efficiency
against one worker, same run) and the scheduling overhead per object."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import report
from pipeline.assets.generate import write_generated
from pipeline.geometry.sampling import sample_view
from pipeline.render.object_views import RenderSpec, render_object
from tasks import parallel

CATS = ("StorageFurniture", "Microwave", "Oven", "Refrigerator", "Safe", "WashingMachine", "Dishwasher", "Printer")


def _render_and_sample(spec: RenderSpec) -> int:
    arrays, _ = render_object(spec)
    for v in range(len(arrays["depth"])):
        sample_view(arrays["depth"][v], arrays["K"][v], arrays["rgb"][v], arrays["link_seg"][v], 5000)
    return len(arrays["depth"])


def _noop(x: int) -> int:
    return x


def _warm(size: int) -> None:
    from pipeline.render.scene import get_camera, get_scene

    get_scene()
    cam = get_camera(size, size, 35.0)
    cam.take_picture()


def run() -> list[dict[str, Any]]:
    rows = []
    size = 400
    with tempfile.TemporaryDirectory() as tmp:
        specs = [RenderSpec(f"s{i}", c, str(write_generated(c, f"s{i}", i, Path(tmp) / c)), 4, size, 35.0, i)
                 for i, c in enumerate(CATS)]
        times = {}
        old = {k: os.environ.get(k) for k in ("DISCO_DASK_MODE", "DISCO_DASK_WORKERS")}
        try:
            for n in (1, 2, 4):
                parallel.reset_client()
                os.environ["DISCO_DASK_MODE"] = "local"
                os.environ["DISCO_DASK_WORKERS"] = str(n)
                client = parallel.get_client()
                client.run(_warm, size)  # shader compile once per worker, outside the timing
                t0 = time.perf_counter()
                views = sum(r for _, r, e in parallel.map_unordered(_render_and_sample, specs) if e is None)
                times[n] = time.perf_counter() - t0
                eff = times[1] / (n * times[n]) if n > 1 else 1.0
                rows.append(report(f"render+sample {size}x{size}, {n} Dask worker(s)", views / times[n], "views/s",
                                   f"1 worker {views / times[1]:.1f} views/s; efficiency = t1 / (n tn)", eff))
            parallel.reset_client()
            os.environ["DISCO_DASK_WORKERS"] = "2"
            client = parallel.get_client()
            items = list(range(200))
            list(parallel.map_unordered(_noop, items[:10]))  # warm
            t0 = time.perf_counter()
            list(parallel.map_unordered(_noop, items))
            t_dask = time.perf_counter() - t0
            t0 = time.perf_counter()
            for x in items:
                _noop(x)
            t_sync = time.perf_counter() - t0
            per = (t_dask - t_sync) / len(items)
            rows.append(report("Dask scheduling overhead per object (LocalCluster, 2 workers)", per * 1000, "ms",
                               f"render+sample of one object {times[2] / len(specs) * 1000:.0f} ms",
                               per / (times[2] / len(specs))))
        finally:
            parallel.reset_client()
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    return rows
