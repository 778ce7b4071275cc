"""The data half: exact FPS against Open3D on real 800x800 views, Render against a bare SAPIEN capture loop, and
the wall time and peak memory of `make dataset` (quick profile)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import best_of, report
from pipeline.assets.generate import write_generated
from pipeline.geometry.camera import backproject
from pipeline.geometry.fps import fps
from pipeline.render.object_views import RenderSpec, render_object

REPO = Path(__file__).resolve().parent.parent


def _views(tmp: Path, size: int = 800) -> list[tuple[np.ndarray, np.ndarray, str]]:
    out = []
    for i, cat in enumerate(("StorageFurniture", "Refrigerator", "Microwave", "WashingMachine")):
        folder = write_generated(cat, f"b{i}", 100 + i, tmp / cat)
        arrays, _ = render_object(RenderSpec(f"b{i}", cat, str(folder), 1, size, 35.0, 7 + i))
        out.append((arrays["depth"][0], arrays["K"][0], cat))
    return out


def bench_fps(views: list[tuple[np.ndarray, np.ndarray, str]], n: int = 20000) -> dict[str, Any]:
    import open3d as o3d

    t_ours = t_o3d = 0.0
    identical = True
    n_pts = []
    for depth, K, _ in views:
        rows, cols = np.nonzero(depth > 0)
        pts = backproject(depth, K)[rows, cols].astype(np.float32)
        n_pts.append(len(pts))
        t0 = time.perf_counter()
        ours = fps(pts, n, start=0)
        t_ours += time.perf_counter() - t0
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
        t0 = time.perf_counter()
        down = np.asarray(pc.farthest_point_down_sample(n, 0).points)
        t_o3d += time.perf_counter() - t0
        # Open3D returns the chosen points in index order, not selection order: compare as sets of points
        identical &= bool(np.array_equal(np.unique(down, axis=0), np.unique(pts[ours].astype(np.float64), axis=0)))
    return report(f"fps {n} of {int(np.mean(n_pts))} foreground points (800x800 views)", t_ours / len(views) * 1000,
                  "ms/view", f"Open3D farthest_point_down_sample {t_o3d / len(views) * 1000:.0f} ms/view, "
                  f"identical={identical}", t_o3d / t_ours, ">= 20x, identical")


def bench_render(tmp: Path, size: int = 800, views: int = 32) -> dict[str, Any]:
    """Render's per-object path (random joints, camera, light; all three buffers; link ids) against a loop that
    only sets the camera and captures the same three buffers, same object, same resolution, same process."""
    import sapien

    from pipeline.geometry.camera import cv_to_sapien_pose
    from pipeline.render.scene import get_camera, load_articulation, remove_articulation

    folder = write_generated("StorageFurniture", "r", 3, tmp / "render_obj")
    spec = RenderSpec("r", "StorageFurniture", str(folder), views, size, 35.0, 1)
    arrays, _ = render_object(spec)  # warm-up: shader compile, camera creation; the views the bare loop redraws
    # best of 3 each: one-shot timings of a few seconds moved by +-10 % between runs here. Not alternated: Render
    # loads (and removes) its own articulation, which must not share the scene with the bare loop's.
    t_ours = best_of(lambda: render_object(spec), repeats=3)
    # the bare loop draws exactly the same pictures: same joint positions, same cameras, same buffers
    art = load_articulation(str(folder / "mobility_annotation_gapartnet.urdf"))
    cam = get_camera(size, size, 35.0)

    def bare() -> None:
        for q, T in zip(arrays["qpos"], arrays["cam2world"], strict=True):
            art.set_qpos(q.astype(np.float32))
            cam.entity.set_pose(sapien.Pose(cv_to_sapien_pose(T)))
            cam.entity.scene.update_render()
            cam.take_picture()
            for buf in ("Color", "Position", "Segmentation"):
                cam.get_picture(buf)

    t_bare = best_of(bare, repeats=3)
    remove_articulation(art)
    return report(f"Render views/s ({size}x{size}, {views} views per object, incl. URDF load)", views / t_ours,
                  "views/s",
                  f"bare SAPIEN capture loop {views / t_bare:.1f} views/s", t_bare / t_ours, ">= 0.8")


def bench_make_dataset() -> list[dict[str, Any]]:
    """`luigi --module tasks MakeDataset --profile quick` in a fresh store root: wall time and the peak total RSS of
    the whole process tree (Luigi process and Dask workers), sampled every 0.2 s."""
    import psutil

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, DISCO_STORE_ROOT=str(Path(tmp) / "stores"), DISCO_NO_LOG_FILE="1")
        cmd = [str(Path(sys.executable).parent / "luigi"), "--module", "tasks", "MakeDataset", "--profile", "quick"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        peak = 0
        stop = threading.Event()

        def sample() -> None:
            nonlocal peak
            root = psutil.Process(proc.pid)
            while not stop.is_set():
                try:
                    procs = [root, *root.children(recursive=True)]
                    peak = max(peak, sum(p.memory_info().rss for p in procs if p.is_running()))
                except psutil.Error:
                    pass
                time.sleep(0.2)

        th = threading.Thread(target=sample, daemon=True)
        th.start()
        _, err = proc.communicate()
        stop.set()
        th.join()
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"make dataset failed:\n{err.decode()[-3000:]}")
        import stores

        n_views = stores.open_store("annotate", root=Path(tmp) / "stores", verify="none")["sem"].shape[0]
    return [report("make dataset (quick profile) wall time", wall, "s", f"{n_views} annotated views, "
                   f"{wall / n_views:.2f} s/view"),
            report("make dataset (quick profile) peak memory, whole process tree", peak / 2**30, "GiB",
                   "machine 24 GiB", peak / (24 * 2**30))]


def run() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        views = _views(Path(tmp))
        rows = [bench_fps(views), bench_render(Path(tmp), views=32), bench_render(Path(tmp), views=4)]
    rows += bench_make_dataset()
    return rows
