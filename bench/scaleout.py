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


PROFILER_OBJECTS = (("Table", "open_drawer"), ("Microwave", "open_door"), ("Bucket", "manipulate_handle"),
                    ("Remote", "press_button"))
"""a generated object per task: the profiler rows run an oracle episode of each, twice over"""


def _episode(folder: str, link: str, task: str) -> float:
    """Seconds of one oracle episode (placement search, control, judge: Python-heavy small numpy work) in the
    calling process."""
    from pipeline.manipulation.episode import Episode, run_episode

    t0 = time.perf_counter()
    run_episode(Episode(folder, link, task, seed=3, image_size=16))
    return time.perf_counter() - t0


def _profiler_rows(tmp: Path) -> list[dict[str, Any]]:
    """The episodes of `PROFILER_OBJECTS` (twice over) in a one-worker LocalCluster with the project's worker
    settings (no statistical profiler, `parallel.WORKER_CONFIG`) and with Dask's defaults: their seconds in the
    worker, summed (imports and shaders warmed first)."""
    import dask
    from distributed import Client, LocalCluster

    from pipeline.assets.gapartnet_io import read_object
    from pipeline.assets.taxonomy import PART_BY_ID
    from pipeline.manipulation.task_spec import task_spec

    jobs = []
    for category, task in PROFILER_OBJECTS:
        folder = write_generated(category, f"{category}-p", 0, tmp / f"{category}-p")
        cls = PART_BY_ID[task_spec(task).part_class].name
        jobs.append((str(folder), next(p.link for p in read_object(folder).parts if p.cls == cls), task))
    seconds = {}
    for name, config in (("project", parallel.WORKER_CONFIG), ("default", {})):
        with dask.config.set(config), LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                                   dashboard_address=None, host="127.0.0.1") as cluster, \
                Client(cluster) as client:
            client.run(_episode, *jobs[-1])
            futures = [client.submit(_episode, *j, pure=False) for j in jobs * 2]
            seconds[name] = sum(client.gather(futures))
    return [report(f"{2 * len(jobs)} oracle episodes in a Dask worker", seconds["project"], "s",
                   f"Dask's default worker (profiler every 10 ms) {seconds['default']:.1f} s",
                   seconds["default"] / seconds["project"])]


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
            parallel.reset_client()
            rows += _profiler_rows(Path(tmp))
        finally:
            parallel.reset_client()
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    return rows
