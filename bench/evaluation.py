"""The evaluation's cost per view on this machine: inference (the network, clustering, ScoreNet, NMS, the NPCS head),
with one view and with `quick`'s test-time views of the point heads, and the RANSAC pose fit of every kept
instance, against the network's forward pass alone (voxelise, sparse UNet, point heads) on the same 20,000-point
view in the same run. The network is randomly initialised (its proposals are
as many as an untrained ScoreNet keeps: a pessimistic count)."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.common import best_of, report
from bench.perception import _view
from models.perception_net import PerceptionNet
from pipeline.evaluation.inference import InferenceConfig, fit_pose, predict_view, single_view_batch
from pipeline.perception.forward import ForwardConfig, point_features
from schemas import get_profile


def run() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        xyz, rgb, _ = _view(Path(tmp))
    torch.manual_seed(0)
    net = PerceptionNet(16, 5).eval()
    cfg = InferenceConfig(forward=ForwardConfig(voxel_size=0.03))
    x = single_view_batch(xyz, rgb)
    with torch.no_grad():
        forward = best_of(lambda: net.heads(point_features(net, x, cfg.forward.voxel_size)))
    pred = predict_view(net, xyz, rgb, cfg)
    infer = best_of(lambda: predict_view(net, xyz, rgb, cfg))
    views = get_profile("quick").test_time_views
    tta_cfg = replace(cfg, test_time_views=views)
    infer_tta = best_of(lambda: predict_view(net, xyz, rgb, tta_cfg))

    def poses() -> None:
        for k, (m, c) in enumerate(zip(pred.masks, pred.classes, strict=True)):
            fit_pose(pred.npcs[m], xyz[m], int(c), np.zeros(3), 1.0, cfg, k)

    pose = best_of(poses, repeats=1)
    ref = f"network forward alone {forward:.3f} s"
    return [report("evaluate: inference per view (quick voxel)", infer, "s", ref, infer / forward),
            report(f"evaluate: RANSAC poses per view ({len(pred.classes)} inst.)", pose, "s", ref, pose / forward),
            report(f"evaluate: inference per view, {views} test-time views (quick)", infer_tta, "s", ref,
                   infer_tta / forward),
            report("evaluate: whole view", infer + pose, "s", ref, (infer + pose) / forward)]
