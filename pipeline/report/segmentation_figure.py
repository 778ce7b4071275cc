"""Evaluation figure like the seed's Figures 3 and 4: for sample test views, the point cloud, the predicted and
ground-truth semantics, the predicted and ground-truth instances, and the predicted boxes, each drawn at the points'
pixels of the camera image (the view as the camera saw it)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from pipeline.evaluation.evaluate_views import EvalArrays, ViewResult
from pipeline.geometry.boxes import box_corners
from pipeline.geometry.camera import project
from pipeline.report.view_figure import EDGES, _class_colour

INSTANCE_COLOURS = plt.get_cmap("tab20")(np.arange(20))[:, :3]


def _instance_colours(ins: np.ndarray) -> np.ndarray:
    out = np.full((len(ins), 3), 0.8)
    m = ins >= 0
    out[m] = INSTANCE_COLOURS[ins[m] % 20]
    return out


def pick_views(results: Sequence[ViewResult], n_views: int) -> list[int]:
    """Indices of up to `n_views` results, evenly spaced among those with a ground-truth part."""
    with_part = [i for i, r in enumerate(results) if len(r.gt.classes)] or list(range(len(results)))
    idx = np.linspace(0, len(with_part) - 1, min(n_views, len(with_part))).round().astype(int)
    return [with_part[i] for i in idx]


def segmentation_figure(results: Sequence[ViewResult], arrays: EvalArrays, title: str,
                        n_views: int = 4, max_boxes: int = 12) -> Any:
    """Figure of `n_views` sample views (rows) x 6 panels (pc, pred sem, gt sem, pred ins, gt ins, pred bbox: the
    boxes of the `max_boxes` best-scored instances, coloured by predicted class)."""
    if arrays.pixel is None or arrays.render_view is None or arrays.K is None:
        raise ValueError("the segmentation figure needs the points' pixels, their render rows and K")
    rv, truth = np.asarray(arrays.render_view), arrays.truth
    chosen = pick_views(results, n_views)
    fig, axes = plt.subplots(len(chosen), 6, figsize=(18, 3.2 * len(chosen)), squeeze=False)
    for row, i in enumerate(chosen):
        r = results[i]
        v = r.view
        pixel = np.asarray(arrays.pixel[v]).astype(np.int64)
        rgb = np.asarray(arrays.rgb[v]) / 255.0
        gt_sem = np.asarray(truth.sem[v]).astype(np.int64)
        gt_ins = np.asarray(truth.ins[v]).astype(np.int64)
        pred_ins = r.prediction.point_instance()
        K = np.asarray(arrays.K[int(rv[v])])
        colours = [rgb, np.stack([_class_colour(c) for c in r.prediction.sem]),
                   np.stack([_class_colour(c) for c in gt_sem]), _instance_colours(pred_ins),
                   _instance_colours(np.where(gt_ins >= 0, gt_ins, -1)), rgb * 0.5 + 0.5]
        names = ["pc", "pred sem", "gt sem", "pred ins", "gt ins", f"pred bbox (top {max_boxes} by score)"]
        lo, hi = pixel.min(0) - 10, pixel.max(0) + 10
        for c, (name, col) in enumerate(zip(names, colours, strict=True)):
            ax = axes[row, c]
            ax.scatter(pixel[:, 1], pixel[:, 0], c=np.clip(col, 0, 1), s=2.0, marker="s", linewidths=0,
                       rasterized=True)
            ax.set_xlim(lo[1], hi[1])
            ax.set_ylim(hi[0], lo[0])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(name)
        ax = axes[row, 5]
        top = set(np.argsort(-r.prediction.scores, kind="stable")[:max_boxes].tolist())
        for k, pose in enumerate(r.poses):
            if not pose.ok or k not in top:
                continue
            uv = project(box_corners(pose.R, pose.t, pose.size), K)  # (8,2) (u, v) = (col, row)
            colour = _class_colour(int(r.prediction.classes[k]))
            for a, b in EDGES:
                ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=colour, linewidth=1.0)
        axes[row, 0].set_ylabel(f"view {v}", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
