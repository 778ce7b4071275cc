"""The perception network's cost on this machine: forward + backward of the 7-level sparse UNet with its point heads
for one real 20,000-point view (800x800 render of a generated object), batch 1 and batch 4, against a dense 3D
convolution of the first UNet level on the same voxels in the same run; and a training step of the 2D teacher
(ResNet-18 sized, 224x224, batch 8); the torch convolution loop against spconv's own CPU loop; and dual-set
clustering through cells against the k-d tree alone. On a machine
with CUDA the same rows run there too."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from bench.common import peak_rss, report
from models.encoder2d import Encoder2D
from models.perception_net import PerceptionNet
from pipeline.assets.generate import write_generated
from pipeline.geometry.sampling import sample_view
from pipeline.perception.batch_losses import Batch, batch_losses
from pipeline.perception.forward import ForwardConfig
from pipeline.perception.inputs import network_input
from pipeline.perception.voxels import grid_size, voxelize
from pipeline.render.object_views import RenderSpec, render_object


def _view(tmp: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xyz (N,3) unit ball, rgb (N,3) in [0,1] and link (N,) ids (-1 none) of one rendered 20,000-point view."""
    folder = write_generated("StorageFurniture", "p", 3, tmp / "p")
    arrays, _ = render_object(RenderSpec("p", "StorageFurniture", str(folder), 1, 800, 35.0, 5))
    s = sample_view(arrays["depth"][0], arrays["K"][0], arrays["rgb"][0], arrays["link_seg"][0], 20000)
    return (*network_input(s["xyz"], s["rgb"], s["center"], float(s["radius"])), s["link"].astype(np.int64))


def _batch(xyz: np.ndarray, rgb: np.ndarray, n: int, device: str) -> Batch:
    views = []
    for b in range(n):  # rotated copies: distinct voxels per view
        a = 0.3 * b
        q = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        views.append(xyz @ q.T)
    pts = torch.from_numpy(np.concatenate(views).astype(np.float32)).to(device)
    k = len(xyz)
    return Batch(pts, torch.from_numpy(np.tile(rgb, (n, 1))).to(device), torch.arange(n).repeat_interleave(k).to(
        device), torch.zeros(n * k, dtype=torch.int64, device=device), torch.full((n * k,), -1, device=device),
        torch.zeros(n * k, 3, device=device), torch.zeros(0, dtype=torch.int64, device=device))


def _step_seconds(fn: Any, repeats: int = 3, device: str = "cpu") -> float:
    fn()  # warm-up
    best = float("inf")
    for _ in range(repeats):
        if device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        fn()
        if device == "cuda":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return best


def _rows(xyz: np.ndarray, rgb: np.ndarray, device: str) -> list[dict[str, Any]]:
    torch.manual_seed(0)
    net = PerceptionNet(16, 7).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    rows = []
    idx, feats, _ = voxelize(torch.from_numpy(xyz), torch.from_numpy(np.concatenate([xyz, rgb], 1)), 0.02)
    g = grid_size(0.02, 7)
    dense = torch.zeros(1, 6, g, g, g, device=device)
    dense[0, :, idx[:, 1].long(), idx[:, 2].long(), idx[:, 3].long()] = feats.T.to(device)
    weight = torch.randn(16, 6, 3, 3, 3, device=device, requires_grad=True)

    def dense_level() -> None:
        F.conv3d(dense, weight, padding=1).square().mean().backward()

    t_dense = _step_seconds(dense_level, device=device)
    for n, warm, limit in ((1, False, 8), (4, False, 8), (4, True, 8), (4, True, 32)):
        batch = _batch(xyz, rgb, n, device)
        cfg = ForwardConfig(max_proposals=limit, fg_threshold=0.0)  # every point foreground: proposals to spare

        def step(batch: Batch = batch, warm: bool = warm, cfg: ForwardConfig = cfg) -> None:
            loss = sum(batch_losses(net, batch, warm, cfg).values())
            opt.zero_grad()
            loss.backward()
            opt.step()

        if device == "cuda":
            torch.cuda.reset_peak_memory_stats()
        t = _step_seconds(step, device=device)
        if device == "cuda":
            mem = f", peak CUDA memory {torch.cuda.max_memory_allocated() / 2**30:.2f} GiB"
        else:
            mem = f", peak memory {peak_rss(step)[1] / 2**30:.2f} GiB (process RSS)"
        heads = f"all heads (after warm-up, at most {limit} proposals)" if warm else "point heads"
        rows.append(report(f"perception fwd+bwd, {len(idx)} voxels a view, batch {n}, {heads} ({device})", t / n,
                           "s/view", f"dense conv3d of the first level on the {g}^3 grid {t_dense:.3f} s{mem}",
                           t_dense / (t / n)))
    teacher = Encoder2D().to(device)
    topt = torch.optim.Adam(teacher.parameters(), lr=1e-3)
    img = torch.rand(8, 3, 224, 224, device=device)
    target = torch.randint(0, 10, (8, 112, 112), device=device)

    def teacher_step() -> None:
        loss = F.cross_entropy(teacher(img)[1], target)
        topt.zero_grad()
        loss.backward()
        topt.step()

    t = _step_seconds(teacher_step, repeats=2, device=device)
    rows.append(report(f"2D teacher train step, 224x224 batch 8 ({device})", t / 8, "s/image",
                       "ResNet-18-sized encoder, 512x112x112 features"))
    return rows


def _quick_step(xyz: np.ndarray, rgb: np.ndarray, threads: int, repeats: int = 3) -> float:
    """Seconds a view of a training step (batch 4, point heads) at `quick`'s voxel 0.03 with `threads` threads."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    net = PerceptionNet(16, 5)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    batch = _batch(xyz, rgb, 4, "cpu")

    def step() -> None:
        loss = sum(batch_losses(net, batch, False, ForwardConfig(voxel_size=0.03)).values())
        opt.zero_grad()
        loss.backward()
        opt.step()

    return _step_seconds(step, repeats) / 4


def _side_by_side(args: tuple[np.ndarray, np.ndarray]) -> float:
    return _quick_step(*args, threads=1, repeats=4)


def _sharing_rows(xyz: np.ndarray, rgb: np.ndarray) -> list[dict[str, Any]]:
    """Why two one-thread training runs share 2 cores (luigi.cfg [training], [resources]): one thread against two,
    and two one-thread processes at once against one alone, all in this run."""
    import multiprocessing as mp

    threads = torch.get_num_threads()
    one, two = _quick_step(xyz, rgb, 1), _quick_step(xyz, rgb, 2)
    with mp.get_context("spawn").Pool(2) as pool:
        pair = pool.map(_side_by_side, [(xyz, rgb)] * 2)
    torch.set_num_threads(threads)
    shared = max(pair)
    return [report("quick train step, 1 thread (voxel 0.03, batch 4)", one, "s/view", f"2 threads {two:.3f} s/view",
                   two / one),
            report("quick train step, 2 one-thread runs at once", shared, "s/view",
                   f"1 run alone {one:.3f} s/view; ratio = throughput gain", 2 * one / shared)]


def _conv_loop_row(xyz: np.ndarray, rgb: np.ndarray) -> dict[str, Any]:
    """The torch convolution loop of `models/spconv_cpu.py` against spconv's own CPU loop (its reference, the same
    values to the bit), in a `quick` training step with one thread, both in this run."""
    from models.spconv_cpu import spconv_reference

    threads = torch.get_num_threads()
    fast = _quick_step(xyz, rgb, 1)
    with spconv_reference():
        slow = _quick_step(xyz, rgb, 1)
    torch.set_num_threads(threads)
    return report("quick train step, torch conv loop, 1 thread", fast, "s/view",
                  f"spconv's own CPU loop {slow:.3f} s/view (bit-identical)", slow / fast)


def _clustering_row(xyz: np.ndarray, link: np.ndarray) -> dict[str, Any]:
    """Dual-set clustering of one view (`dual_set_proposals`: cells where the points are dense, else the k-d tree)
    against the k-d tree alone, the same components. Every link but the largest (the body) is a part whose label
    is its id mod 9 + 1; the offsets are the true ones to the part's centre plus 0.01 of noise, about what a
    trained offset head gives, so the shifted set holds dense clumps."""
    from pipeline.perception.clustering import ball_components, dual_set_proposals

    p = xyz.astype(np.float64)
    body = np.bincount(link + 1).argmax() - 1
    labels = np.where((link >= 0) & (link != body), link % 9 + 1, 0)
    offsets = np.zeros_like(p)
    for k in np.unique(link[labels > 0]):
        offsets[link == k] = p[link == k].mean(0) - p[link == k]
    offsets += np.random.default_rng(0).normal(0, 0.01, p.shape) * (labels > 0)[:, None]
    fast = _step_seconds(lambda: dual_set_proposals(p, offsets, labels))
    slow = _step_seconds(lambda: [ball_components(q, labels, 0.03, 5, dense_occupancy=np.inf)
                                  for q in (p, p + offsets)], repeats=1)
    return report("dual-set clustering, 1 view (cells + k-d tree)", fast, "s",
                  f"k-d tree alone {slow:.3f} s (the same components)", slow / fast)


def _voxel_key_row(xyz: np.ndarray) -> dict[str, Any]:
    from pipeline.perception.voxels import unique_rows

    pts = torch.from_numpy(np.concatenate([xyz] * 4))
    keys = torch.cat([torch.arange(4).repeat_interleave(len(xyz))[:, None],
                      torch.floor((pts.double() + 1) / 0.03).long()], 1)
    fast = _step_seconds(lambda: unique_rows(keys))
    slow = _step_seconds(lambda: torch.unique(keys, dim=0, return_inverse=True))
    return report("voxel keys, 4 views (unique_rows)", fast, "s", f"torch.unique(dim=0) {slow:.3f} s", slow / fast)


def run() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        xyz, rgb, link = _view(Path(tmp))
    rows = [_clustering_row(xyz, link), _voxel_key_row(xyz), _conv_loop_row(xyz, rgb), *_sharing_rows(xyz, rgb),
            *_rows(xyz, rgb, "cpu")]
    if torch.cuda.is_available():
        rows += _rows(xyz, rgb, "cuda")
    return rows
