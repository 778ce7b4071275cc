"""Per-view point clouds: back-project the foreground, farthest-point-sample N points, unit-ball normalisation."""

from __future__ import annotations

import numpy as np

from pipeline.geometry.camera import backproject
from pipeline.geometry.fps import fps
from pipeline.skip import SkipObject


def unit_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(N,3) points, N >= 1, metres -> centre (3,) = midpoint of the min/max corner and radius = max distance to it
    (docs/conventions.md §8), metres."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"points must be (N, 3) with N >= 1, got {p.shape}")
    c = (p.min(0) + p.max(0)) / 2
    return c, float(np.linalg.norm(p - c, axis=1).max())


def sample_view(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray, link_seg: np.ndarray, n: int,
                start: int = 0) -> dict[str, np.ndarray]:
    """One view -> N points. depth (H,W) metres, K (3,3), rgb (H,W,3) uint8, link_seg (H,W) int16 (-1 = background).

    Returns xyz (N,3) float32 OpenCV camera frame metres, rgb (N,3) uint8, pixel (N,2) int32 (row, col), link (N,)
    int16, center (3,), radius (). Foreground = link_seg >= 0 with depth > 0. Raises SkipObject when the view has
    fewer foreground pixels than N (never padded with duplicates). FPS starts at foreground pixel `start` in raster
    order."""
    if depth.ndim != 2 or link_seg.shape != depth.shape or rgb.shape != (*depth.shape, 3):
        raise ValueError(f"depth (H,W), link_seg (H,W) and rgb (H,W,3) must agree, got {depth.shape}, "
                         f"{link_seg.shape}, {rgb.shape}")
    fg = (link_seg >= 0) & (depth > 0)
    rows, cols = np.nonzero(fg)
    if len(rows) < n:
        raise SkipObject(f"only {len(rows)} foreground pixels, fewer than the {n} points asked for")
    pts = backproject(depth, K)[rows, cols]
    idx = fps(pts, n, start=start)
    xyz = pts[idx]
    c, r = unit_ball(xyz)
    return {"xyz": xyz.astype(np.float32), "rgb": rgb[rows[idx], cols[idx]].astype(np.uint8),
            "pixel": np.stack([rows[idx], cols[idx]], 1).astype(np.int32),
            "link": link_seg[rows[idx], cols[idx]].astype(np.int16), "center": c, "radius": np.float64(r)}
