"""One annotated view as a figure (as the seed's Figure 3): RGB, depth, semantic and instance labels, NPCS as colour,
and the posed part boxes over the point cloud.

`view_figure(d)` takes the arrays of one view (`stores.view_data(N)` gives them) and returns the matplotlib Figure;
it opens no store. `make show-view VIEW=N` (`python -m tasks.figures_cli show-view --view N`) writes it to a PNG."""

from __future__ import annotations

import logging
from typing import Any

import matplotlib.patches
import matplotlib.pyplot as plt
import numpy as np

from pipeline.assets.taxonomy import PART_NAMES
from pipeline.report.assets_sheet import PART_COLOURS

log = logging.getLogger(__name__)
EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def _class_colour(cls: int) -> np.ndarray:
    if cls <= 0:
        return np.array([0.75, 0.75, 0.75])
    return np.asarray(PART_COLOURS[PART_NAMES[cls]], dtype=np.float64)


def view_figure(d: dict[str, Any]) -> Any:
    """A matplotlib Figure of one view. `d`: the dict of `stores.view_data(view)` (rgb, depth, pixel, xyz, sem, ins,
    npcs, inst_class, inst_bbox, inst_joint_type / axis / origin, radius, view, render_view, category, object_id)."""
    fig = plt.figure(figsize=(18, 9))
    grid = fig.add_gridspec(2, 5, height_ratios=[1.0, 1.25])
    rows, cols = d["pixel"][:, 0], d["pixel"][:, 1]
    h, w = d["depth"].shape
    panels = [("RGB", None), ("depth (m)", None), ("semantic", None), ("instance", None), ("NPCS", None)]
    for i, (title, _) in enumerate(panels):
        ax = fig.add_subplot(grid[0, i])
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        if i == 0:
            ax.imshow(d["rgb"])
        elif i == 1:
            dep = np.where(d["depth"] > 0, d["depth"], np.nan)
            im = ax.imshow(dep, cmap="viridis")
            fig.colorbar(im, ax=ax, fraction=0.046)
        else:
            ax.imshow(np.full((h, w, 3), 1.0))
            if i == 2:
                colours = np.stack([_class_colour(int(c)) for c in d["sem"]])
            elif i == 3:
                cmap = plt.get_cmap("tab20")
                colours = np.array([(0.8, 0.8, 0.8, 1.0) if k < 0 else cmap(k % 20) for k in d["ins"]])[:, :3]
            else:
                colours = np.where((d["sem"] > 0)[:, None], np.clip(d["npcs"] + 0.5, 0, 1), 0.85)
            ax.scatter(cols, rows, c=colours, s=0.5, marker="s", linewidths=0)
            ax.set_xlim(0, w)
            ax.set_ylim(h, 0)
    ax3 = fig.add_subplot(grid[1, :], projection="3d")
    xyz = d["xyz"]
    sub = slice(None, None, max(1, len(xyz) // 6000))
    ax3.scatter(xyz[sub, 0], xyz[sub, 2], -xyz[sub, 1], c=np.stack([_class_colour(int(c)) for c in d["sem"][sub]]),
                s=0.6, linewidths=0)
    for cls, box, jt, axis, origin in zip(d["inst_class"], d["inst_bbox"], d["inst_joint_type"],
                                          d["inst_joint_axis"], d["inst_joint_origin"], strict=True):
        colour = _class_colour(int(cls))
        for a, b in EDGES:
            ax3.plot([box[a, 0], box[b, 0]], [box[a, 2], box[b, 2]], [-box[a, 1], -box[b, 1]], color=colour, lw=1.2)
        if jt in ("revolute", "continuous", "prismatic"):
            end = origin + 0.3 * float(d["radius"]) * axis
            ax3.plot([origin[0], end[0]], [origin[2], end[2]], [-origin[1], -end[1]], color="k", lw=2)
    ax3.set_box_aspect(tuple(float(v) for v in np.ptp(xyz[:, [0, 2, 1]], axis=0) + 1e-3))
    ax3.view_init(elev=20, azim=-70)
    ax3.set_title("points (camera frame) with posed part boxes and joint axes (black)")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("z, depth (m)")
    ax3.set_zlabel("-y, up (m)")
    present = sorted({int(c) for c in d["inst_class"]})
    handles = [matplotlib.patches.Patch(color=tuple(float(v) for v in _class_colour(c))[:3],  # type: ignore[arg-type]
                                        label=PART_NAMES[c]) for c in present]
    if handles:
        fig.legend(handles=handles, loc="lower left", fontsize=8)
    fig.suptitle(f"view {d['view']} (render view {d['render_view']}): {d['category']} {d['object_id']}, "
                 f"{len(d['inst_class'])} part instances")
    fig.tight_layout()
    return fig
