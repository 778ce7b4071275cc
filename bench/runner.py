"""The per-item runner's overhead: each per-item stage (render, points, annotate, generated) run as a stage
(upstream verification, fan-out, work area, store write, commit) against a plain loop that reads the same inputs and
calls the same pure function on the same objects, in the same process and the same run (synchronous mode, so both
use one core), and against that loop writing its arrays once with zarr at the end. Ratio = loop time / stage time
(target >= 0.9); the process's peak RSS during each, sampled."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from bench.common import peak_rss, report
from schemas import PROFILES

PROFILE = "bench-runner"


def _loop(task: Any, out: Path | None = None) -> None:
    """The plain loop: the same items, the same reads, the same function; results dropped, or (with `out`) kept
    and written once into a plain zarr group at the end, each array concatenated over the objects with the
    store's codecs and chunks (what any stage must at least write)."""
    from tasks.item_blocks import create_array, fill_of
    from tasks.runner import run_item

    inputs = {name: t.output().open(verify="none") for name, t in task.upstream().items()}
    paths = {name: str(s.path) for name, s in inputs.items()}
    fn = type(task).function
    kept: dict[str, list[np.ndarray]] = {}
    for item in task.items(inputs):
        try:
            arrays, _ = run_item(item, fn, paths)
        except Exception:  # noqa: BLE001 - a skipped object costs the same in both
            continue
        if out is not None:
            for name, a in arrays.items():
                kept.setdefault(name, []).append(np.asarray(a))
    if out is None:
        return
    group = zarr.open_group(str(out), mode="w", zarr_format=3)
    for name, blocks in kept.items():
        spec = task.contract.array(name)
        inner = np.max([b.shape[1:] for b in blocks], axis=0) if blocks[0].ndim > 1 else []
        data = np.full((sum(len(b) for b in blocks), *inner), fill_of(spec),
                       dtype=object if spec.dtype == "str" else spec.dtype)
        off = 0
        for b in blocks:
            data[(slice(off, off + len(b)), *(slice(0, s) for s in b.shape[1:]))] = b
            off += len(b)
        create_array(group, spec, data.shape)[...] = data.astype(str) if spec.dtype == "str" else data
    shutil.rmtree(out)


def _stage(task: Any, root: Path) -> None:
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
            best = {"loop": float("inf"), "write": float("inf"), "stage": float("inf")}
            mem = {"loop": 0, "write": 0, "stage": 0}
            runs = {"loop": lambda task=task: _loop(task), "write": lambda task=task: _loop(task, root / "plain"),
                    "stage": lambda task=task: _stage(task, root)}
            for _ in range(2):  # alternated, best of 2: drift of the machine affects all alike
                for name, fn in runs.items():
                    t, m = peak_rss(fn)
                    best[name], mem[name] = min(best[name], t), max(mem[name], m)
            assert luigi.build([task], local_scheduler=True, log_level="WARNING")
            n = task.output().open(verify="none").meta.n_objects
            peaks = ", ".join(f"{k} {v / 2**20:.0f} MiB" for k, v in mem.items())
            rows.append(report(f"runner: {task.STAGE} stage vs plain loop ({n} objects, quick sizes)", best["stage"],
                               "s", f"plain loop {best['loop']:.2f} s (compute only); peak RSS {peaks}",
                               best["loop"] / best["stage"], ">= 0.9"))
            rows.append(report(f"runner: {task.STAGE} stage vs plain loop + one zarr write", best["stage"], "s",
                               f"plain loop writing its arrays once {best['write']:.2f} s",
                               best["write"] / best["stage"], ">= 0.9"))
    del PROFILES[PROFILE]
    return rows
