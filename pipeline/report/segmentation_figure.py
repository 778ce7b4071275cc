"""Evaluation figure like the seed's Figures 3 and 4: for sample test views, the point cloud, the predicted and
ground-truth semantics, the predicted and ground-truth instances, and the predicted boxes, each drawn at the points'
pixels of the camera image (the view as the camera saw it)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from pipeline.evaluation.evaluate_views import EvalArrays
from pipeline.geometry.boxes import box_corners
from pipeline.geometry.camera import project
from pipeline.report.view_figure import EDGES, _class_colour

INSTANCE_COLOURS = plt.get_cmap("tab20")(np.arange(20))[:, :3]


def _instance_colours(ins: np.ndarray) -> np.ndarray:
    out = np.full((len(ins), 3), 0.8)
    m = ins >= 0
    out[m] = INSTANCE_COLOURS[ins[m] % 20]
    return out


def pick_views(gt_count: np.ndarray, n_views: int) -> list[int]:
    """Indices of up to `n_views` views, evenly spaced among those with a ground-truth part (gt_count (V,10): the
    views' ground-truth instances per class)."""
    with_part = [i for i in range(len(gt_count)) if int(np.asarray(gt_count[i]).sum())] or list(range(len(gt_count)))
    idx = np.linspace(0, len(with_part) - 1, min(n_views, len(with_part))).round().astype(int)
    return [with_part[i] for i in idx]


def segmentation_figure(table: Mapping[str, Any], rows: np.ndarray, arrays: EvalArrays, title: str,
                        n_views: int = 4, max_boxes: int = 12) -> Any:
    """Figure of `n_views` sample views among view rows `rows` of an evaluate table (rows) x 6 panels (pc, pred
    sem, gt sem, pred ins, gt ins, pred bbox: the boxes of the `max_boxes` best-scored instances, coloured by
    predicted class)."""
    if arrays.pixel is None or arrays.render_view is None or arrays.K is None:
        raise ValueError("the segmentation figure needs the points' pixels, their render rows and K")
    rv, truth = np.asarray(arrays.render_view), arrays.truth
    rows = np.asarray(rows)
    chosen = rows[pick_views(np.asarray(table["view_gt_count"])[rows], n_views)]
    pred_view, scores = np.asarray(table["pred_view"]), np.asarray(table["pred_score"])
    fig, axes = plt.subplots(len(chosen), 6, figsize=(18, 3.2 * len(chosen)), squeeze=False)
    for row, i in enumerate(chosen.tolist()):
        v = int(table["view"][i])
        pixel = np.asarray(arrays.pixel[v]).astype(np.int64)
        rgb = np.asarray(arrays.rgb[v]) / 255.0
        gt_sem = np.asarray(truth.sem[v]).astype(np.int64)
        gt_ins = np.asarray(truth.ins[v]).astype(np.int64)
        pred_sem = np.asarray(table["pred_sem"][i]).astype(np.int64)
        pred_ins = np.asarray(table["pred_ins"][i]).astype(np.int64)
        K = np.asarray(arrays.K[int(rv[v])])
        colours = [rgb, np.stack([_class_colour(c) for c in pred_sem]),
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
        own = np.flatnonzero(pred_view == v)
        for k in own[np.argsort(-scores[own], kind="stable")[:max_boxes]].tolist():
            if not bool(table["pred_pose_ok"][k]):
                continue
            corners = box_corners(np.asarray(table["pred_R"][k]), np.asarray(table["pred_t"][k]),
                                  np.asarray(table["pred_size"][k]))
            uv = project(corners, K)  # (8,2) (u, v) = (col, row)
            colour = _class_colour(int(table["pred_class"][k]))
            for a, b in EDGES:
                ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=colour, linewidth=1.0)
        axes[row, 0].set_ylabel(f"view {v}", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
