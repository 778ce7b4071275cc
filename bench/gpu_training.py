"""`python -m bench.gpu_training --root DIR [--steps N]`: a few hundred steps of the `paper` profile's training
(its network depth, voxel size, batch size, proposals per batch and learning rate) on the data half in DIR (views
of `train` objects, render colours, augmented as training does), on CUDA where torch sees it. Prints s/view with
the point heads and with every head, and the peak memory, as one JSON line each (`scripts/gpu-check.sh`)."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch

import stores
from models.perception_net import PerceptionNet
from pipeline.perception.batch_losses import output_losses
from pipeline.perception.forward import forward
from pipeline.perception.inputs import sample_augmentation
from pipeline.perception.perception_training import total_loss
from pipeline.perception.view_data import ViewReader, augmented, collate, select_views
from pipeline.seeding import rng_for
from schemas.profile import get_profile
from tasks.train_perception import TrainPerception
from tasks.training_stage import view_arrays

log = logging.getLogger("bench.gpu_training")


def run(root: Path, steps: int, warmup: int) -> list[dict[str, object]]:
    p = get_profile("paper")
    device = "cuda" if torch.cuda.is_available() else "cpu"
    inputs = {n: stores.open(n, root=root) for n in ("points", "annotate", "render")}
    pts, ann, ren = inputs["points"], inputs["annotate"], inputs["render"]
    sel = select_views(pts.read("view_object"), ann.read("view_has_part"), ren.read("object_id"), ren.read("split"),
                       ann.read("inst_view"), ann.read("inst_class"), p.val_fraction, p.seed)
    reader = ViewReader(view_arrays(inputs))
    torch.manual_seed(0)
    net = PerceptionNet(16, p.unet_levels).to(device)
    opt = torch.optim.Adam(net.parameters(), lr=p.learning_rate)
    cfg = TrainPerception(profile="paper").config().forward  # the stage's own forward settings, one source
    seconds: dict[bool, list[float]] = {False: [], True: []}
    if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
    for step in range(steps):
        rng = rng_for(0, "gpu_check", str(step))
        views = [augmented(reader.view(int(v)), sample_augmentation(rng), rng)
                 for v in rng.choice(sel.train, p.batch_size, replace=len(sel.train) < p.batch_size).tolist()]
        x = collate(views, device)
        heads = step >= warmup
        if device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        loss = total_loss(output_losses(forward(net, x, cfg, heads), x), 0.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if device == "cuda":
            torch.cuda.synchronize()
        seconds[heads].append((time.perf_counter() - t0) / len(views))
        if step % 50 == 0:
            log.info("step %d/%d loss %.3f", step, steps, float(loss.detach()))
    memory = torch.cuda.max_memory_allocated() / 2**30 if device == "cuda" else float("nan")
    return [{"name": f"paper training step, {'every head' if h else 'point heads'} ({device})",
             "s_per_view": float(np.median(s[1:] if len(s) > 1 else s)), "steps": len(s),
             "batch": p.batch_size, "levels": p.unet_levels, "voxel": p.voxel_size,
             "peak_cuda_gib": memory} for h, s in seconds.items() if s]


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--root", type=Path, required=True, help="a store root holding points, annotate and render")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=100, help="steps with the point heads only")
    args = ap.parse_args()
    for row in run(args.root, args.steps, min(args.warmup, max(args.steps - 2, 0))):
        print(json.dumps(row))


if __name__ == "__main__":
    main()
