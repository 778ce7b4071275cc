"""The per-item runner's overhead: each per-item stage (render, points, annotate, generated) run as a stage
(upstream verification, fan-out, work area, store write, commit) against a plain loop that reads the same inputs and
calls the same pure function on the same objects, in the same process and the same run (synchronous mode, so both
use one core). Ratio = loop time / stage time (target >= 0.9); the process's peak RSS during each, sampled."""

from __future__ import annotations

import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import psutil

from bench.common import report
from schemas import PROFILES

PROFILE = "bench-runner"


def _peak(fn: Callable[[], Any]) -> tuple[float, int]:
    """(seconds, peak RSS of this process in bytes while `fn()` ran), RSS sampled every 20 ms."""
    proc = psutil.Process()
    peak = proc.memory_info().rss
    stop = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not stop.is_set():
            peak = max(peak, proc.memory_info().rss)
            time.sleep(0.02)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    t0 = time.perf_counter()
    fn()
    seconds = time.perf_counter() - t0
    stop.set()
    th.join()
    return seconds, peak


def _loop(task: Any) -> None:
    """The plain loop: the same items, the same reads, the same function; results dropped."""
    from tasks.runner import run_item

    inputs = {name: t.output().open(verify="none") for name, t in task.upstream().items()}
    paths = {name: str(s.path) for name, s in inputs.items()}
    fn = type(task).function
    for item in task.items(inputs):
        try:
            run_item(item, fn, paths)
        except Exception:  # noqa: BLE001 - a skipped object costs the same in both
            pass


def _stage(task: Any, root: Path) -> None:
    import shutil

    task.run()
    shutil.rmtree(root / task.STAGE)  # so that the next repeat builds it again


def run() -> list[dict[str, Any]]:
    os.environ["DISCO_DASK_MODE"] = "sync"
    PROFILES[PROFILE] = PROFILES["quick"].model_copy(update={
        "name": PROFILE, "objects_per_category": 1, "intra_test_per_category": 0, "objects_per_unseen_category": 1})
    import luigi

    from tasks import Annotate, GenerateImages, Render, SamplePoints

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for cls in (Render, SamplePoints, Annotate, GenerateImages):
            task = cls(profile=PROFILE, store_root=str(root))
            assert luigi.build(list(task.upstream().values()), local_scheduler=True, log_level="WARNING")
            _loop(task)  # warm-up: SAPIEN's first picture, imports, page cache
            best_loop = best_stage = float("inf")
            mem_loop = mem_stage = 0
            for _ in range(2):  # alternated, best of 2: drift of the machine affects both alike
                t, m = _peak(lambda task=task: _loop(task))
                best_loop, mem_loop = min(best_loop, t), max(mem_loop, m)
                t, m = _peak(lambda task=task: _stage(task, root))
                best_stage, mem_stage = min(best_stage, t), max(mem_stage, m)
            assert luigi.build([task], local_scheduler=True, log_level="WARNING")
            n = task.output().open(verify="none").meta.n_objects
            rows.append(report(f"runner: {task.STAGE} stage vs plain loop ({n} objects, quick sizes)", best_stage,
                               "s", f"plain loop {best_loop:.2f} s; peak memory stage {mem_stage / 2**20:.0f} MiB, "
                               f"loop {mem_loop / 2**20:.0f} MiB", best_loop / best_stage, ">= 0.9"))
    del PROFILES[PROFILE]
    return rows
