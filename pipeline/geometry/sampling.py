"""Per-view point clouds: back-project the foreground, farthest-point-sample N points, unit-ball normalisation."""

from __future__ import annotations

import numpy as np

from pipeline.geometry.camera import backproject
from pipeline.geometry.fps import fps
from pipeline.skip import SkipObject


def unit_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) = midpoint of the min/max corner and radius = max distance to it (GAPART.md §5), metres."""
    p = np.asarray(points, dtype=np.float64)
    c = (p.min(0) + p.max(0)) / 2
    return c, float(np.linalg.norm(p - c, axis=1).max())


def sample_view(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray, link_seg: np.ndarray, n: int,
                start: int = 0) -> dict[str, np.ndarray]:
    """One view -> N points. depth (H,W) metres, K (3,3), rgb (H,W,3) uint8, link_seg (H,W) int16 (-1 = background).

    Returns xyz (N,3) float32 OpenCV camera frame metres, rgb (N,3) uint8, pixel (N,2) int32 (row, col), link (N,)
    int16, center (3,), radius (). Foreground = link_seg >= 0 with depth > 0. Raises SkipObject when the view has
    fewer foreground pixels than N (never padded with duplicates). FPS starts at foreground pixel `start` in raster
    order."""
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
