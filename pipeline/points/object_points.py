"""SamplePoints' per-object function: every view of one object -> N farthest-point-sampled points per usable view."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.geometry.sampling import sample_view
from pipeline.skip import SkipObject

OUTPUTS = ("xyz", "rgb", "pixel", "link", "center", "radius")


def sample_object(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray, link_seg: np.ndarray, view_ids: np.ndarray,
                  view_numbers: np.ndarray, n_points: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Sample the V views of one object.

    depth (V,H,W) float32 metres (0 = background), K (V,3,3), rgb (V,H,W,3) uint8, link_seg (V,H,W) int16 (-1 =
    background), view_ids (V,) the views' indices in the render store, view_numbers (V,) their numbers within the
    object (for skip keys), n_points N.
    Returns, over the U usable views: xyz (U,N,3) float32 OpenCV camera frame metres, rgb (U,N,3) uint8, pixel
    (U,N,2) int32 (row, col), link (U,N) int16, center (U,3) metres, radius (U,) metres, render_view (U,) int64;
    and info {"skipped": [(view number, reason)]} for views with fewer foreground pixels than N.
    """
    out: dict[str, list[Any]] = {k: [] for k in (*OUTPUTS, "render_view")}
    skipped: list[tuple[int, str]] = []
    for i in range(len(view_ids)):
        try:
            s = sample_view(depth[i], K[i], rgb[i], link_seg[i], n_points)
        except SkipObject as exc:
            skipped.append((int(view_numbers[i]), str(exc)))
            continue
        for k in OUTPUTS:
            out[k].append(s[k])
        out["render_view"].append(int(view_ids[i]))
    shapes = {"xyz": (0, n_points, 3), "rgb": (0, n_points, 3), "pixel": (0, n_points, 2), "link": (0, n_points),
              "center": (0, 3), "radius": (0,), "render_view": (0,)}
    arrays = {k: (np.stack(v) if v else np.zeros(shapes[k])) for k, v in out.items()}
    return arrays, {"skipped": skipped}
