"""Randomised views of one object (docs/conventions.md §6): joint positions, camera, ambient light, and the
capture of RGB, metric depth and per-pixel link ids with SAPIEN.

Per view: joint positions uniform within their limits (continuous joints over a full turn); a camera in front of the
object at polar angle 30-80° and azimuth 120-240° (Camera also -60..60°) looking at the centre of the posed object,
rotated randomly by up to ±5°, at the closest distance where the whole posed object fits in the frame, times a
per-category multiplier from the reference ranges (so it fills most of the frame and is never cut off); ambient light
0.5 dimmed uniformly in [10%, 90%]; background pixels one fixed colour (`BACKGROUND_RGB`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.assets.gapartnet_io import mesh_vertices
from pipeline.geometry.camera import cv_to_sapien_pose, look_at

REFERENCE_DISTANCE = {"Box": (3.5, 4.5), "Camera": (3.5, 4.5), "StorageFurniture": (4.1, 5.2), "Table": (3.8, 4.5),
                      "TrashCan": (4.0, 5.5), "Keyboard": (3.0, 3.5)}
"""the reference renderer's distance ranges for unit-size objects; all other categories (3.5, 4.1)"""
DEFAULT_DISTANCE = (3.5, 4.1)
MAX_TILT_DEG = 5.0
AMBIENT_BASE = 0.5
BACKGROUND_RGB = (0, 0, 0)
"""colour of every pixel that sees no object, whatever the light"""


def distance_multiplier_range(category: str) -> tuple[float, float]:
    """Multipliers (lo, hi) of the fit-the-frame distance: the reference range relative to 3.5, never below 1, and
    always as wide (relative) as the reference range: hi = lo * (range hi / range lo). Only a range that starts
    below 3.5 (Keyboard, [3.0, 3.5]) differs from plain division by 3.5, which would have left it [1, 1]."""
    lo, hi = REFERENCE_DISTANCE.get(category, DEFAULT_DISTANCE)
    base = DEFAULT_DISTANCE[0]
    if lo >= base:
        return lo / base, hi / base
    return 1.0, hi / lo


def rest_qpos(limits: np.ndarray) -> np.ndarray:
    """(D,) every joint at its modelled position, 0, clipped into its (D,2) limits: the closed state of doors,
    drawers and buttons as the URDFs model them (PartNet-Mobility and the generator alike; lids and bucket handles
    may rest at an end instead)."""
    lim = np.asarray(limits, np.float64).reshape(-1, 2)
    return np.clip(0.0, lim[:, 0], lim[:, 1])  # infinite limits (continuous joints) leave 0


def sample_qpos(rng: np.random.Generator, limits: np.ndarray, types: list[str]) -> np.ndarray:
    """(D,) joint positions uniform within (D,2) limits; continuous joints uniform over a full turn."""
    q = np.empty(len(types))
    for i, (t, (lo, hi)) in enumerate(zip(types, limits, strict=True)):
        if t == "continuous" or not np.isfinite(lo) or not np.isfinite(hi):
            q[i] = rng.uniform(-np.pi, np.pi)
        else:
            q[i] = rng.uniform(lo, hi)
    return q


def fit_distance(points: np.ndarray, centre: np.ndarray, direction: np.ndarray, R: np.ndarray, fovy_deg: float,
                 margin: float = 0.05) -> float:
    """Smallest distance d (metres) along the unit `direction` from `centre` at which a camera with orientation R
    (3,3 OpenCV axes as columns) sees every one of `points` (M,3) inside its square image, `margin` (a fraction of
    the half-width) from the border."""
    limit = np.tan(np.radians(fovy_deg) / 2.0) * (1.0 - margin)
    radius = float(np.linalg.norm(points - centre, axis=1).max())

    def fits(d: float) -> bool:
        local = (points - (centre + d * direction)) @ R
        z = local[:, 2]
        if np.any(z <= 1e-3):
            return False
        return bool(np.all(np.abs(local[:, :2]) <= limit * z[:, None]))

    lo, hi = 0.0, radius / np.sin(np.arctan(limit) / 2.0) + radius
    while not fits(hi):  # pragma: no cover - tilt larger than the field of view
        hi *= 2.0
    for _ in range(40):
        mid = (lo + hi) / 2.0
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


def sample_camera(rng: np.random.Generator, category: str, points: np.ndarray, fovy_deg: float) -> np.ndarray:
    """(4,4) OpenCV cam2world looking at the posed object (points (M,3) world metres) from its front: direction
    from the polar / azimuth ranges, a random tilt within ±5°, then the closest distance at which the whole object
    fits in the frame (5% margin), times a per-category multiplier (the reference ranges relative to 3.5)."""
    polar = np.radians(rng.uniform(30.0, 80.0))
    if category == "Camera" and rng.uniform() < 0.5:
        azimuth = np.radians(rng.uniform(-60.0, 60.0))
    else:
        azimuth = np.radians(rng.uniform(120.0, 240.0))
    direction = np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    centre = (points.min(0) + points.max(0)) / 2.0
    T = look_at(centre + direction, centre)
    axis = rng.normal(size=3)
    tilt = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(-MAX_TILT_DEG, MAX_TILT_DEG)))
    T[:3, :3] = T[:3, :3] @ tilt.as_matrix()
    lo, hi = distance_multiplier_range(category)
    dist = fit_distance(points, centre, direction, T[:3, :3], fovy_deg) * rng.uniform(lo, hi)
    T[:3, 3] = centre + dist * direction
    return T


def read_obj_vertices(path: Path, max_vertices: int = 4000) -> np.ndarray:
    """(V,3) vertices of a mesh file, metres in the file's frame (read with trimesh), evenly subsampled to at most
    `max_vertices`. Only their bounding box and extreme projections are used (camera fit), so the vertex order,
    which trimesh groups by material, does not matter."""
    v = np.unique(mesh_vertices(Path(path)), axis=0)  # trimesh repeats shared corners; the fit needs each once
    if len(v) > max_vertices:
        v = v[np.linspace(0, len(v) - 1, max_vertices).astype(int)]
    return v


def link_vertices(visuals: dict[str, list[tuple[Path, np.ndarray, np.ndarray]]]) -> dict[str, np.ndarray]:
    """link -> (V,3) visual vertices in the link frame (visual origins and scales applied)."""
    out = {}
    for link, items in visuals.items():
        parts = []
        for path, T, scale in items:
            if path.suffix.lower() != ".obj" or not path.is_file():
                continue
            v = read_obj_vertices(path) * scale
            parts.append(v @ T[:3, :3].T + T[:3, 3])
        if parts:
            out[link] = np.concatenate(parts)
    return out


def posed_vertices(vertices: dict[str, np.ndarray], poses: dict[str, np.ndarray]) -> np.ndarray:
    """(M,3) world vertices of every link at its pose (4,4)."""
    return np.concatenate([v @ poses[k][:3, :3].T + poses[k][:3, 3] for k, v in vertices.items() if k in poses])


@dataclass
class Capture:
    """One rendered view: rgb (H,W,3) uint8, depth (H,W) float32 metres (0 = background), link_seg (H,W) int16."""

    rgb: np.ndarray
    depth: np.ndarray
    link_seg: np.ndarray


_BACKGROUND_CHECKED = False


def capture(camera: Any, cam2world: np.ndarray, id_to_link: dict[int, int], out: Capture | None = None) -> Capture:
    """Take one picture with `camera` placed at the OpenCV pose `cam2world`; map SAPIEN entity ids to link indices.
    With `out`, the buffers are written into its arrays (no allocation per view)."""
    import sapien

    camera.entity.set_pose(sapien.Pose(cv_to_sapien_pose(cam2world)))
    scene = camera.entity.scene
    scene.update_render()
    camera.take_picture()
    color = camera.get_picture("Color")
    pos = camera.get_picture("Position")
    seg = camera.get_picture("Segmentation")
    h, w = pos.shape[:2]
    if out is None:
        out = Capture(np.empty((h, w, 3), np.uint8), np.empty((h, w), np.float32), np.empty((h, w), np.int16))
    # SAPIEN leaves background at Position (0, 0, 0, 1) and entity id 0 (no link has id 0), so one pass each suffices
    np.negative(pos[..., 2], out=out.depth)
    tmp = np.multiply(color[..., :3], np.float32(255.0))
    tmp += np.float32(0.5)
    np.clip(tmp, 0.0, 255.0, out=tmp)
    out.rgb[...] = tmp  # truncating cast of x + 0.5: rounds to nearest
    out.rgb[out.depth == 0] = BACKGROUND_RGB
    ids = seg[..., 1]
    top = max(max(id_to_link, default=0), int(ids.max()))
    lut = np.full(top + 1, -1, dtype=np.int16)
    for k, v in id_to_link.items():
        if k == 0:
            raise RuntimeError("a link has SAPIEN entity id 0, which is the background's")
        lut[k] = v
    np.take(lut, ids, out=out.link_seg)
    global _BACKGROUND_CHECKED
    if not _BACKGROUND_CHECKED:  # once per process: the one-pass conversions above rely on SAPIEN's background
        bg = pos[..., 3] >= 1.0
        if np.any(pos[bg][:, :3]) or np.any(ids[bg]):  # pragma: no cover - SAPIEN's convention changed
            raise RuntimeError("SAPIEN's background pixels are not Position (0,0,0,1) / entity id 0")
        _BACKGROUND_CHECKED = bool(bg.any())
    return out


def check_view(depth: np.ndarray, link_seg: np.ndarray) -> str | None:
    """None for a usable view, else the reason to skip it (NaN depth, out of frame, cut off at the border)."""
    fg = link_seg >= 0
    if not np.all(np.isfinite(depth)):
        return f"NaN or inf depth in {int((~np.isfinite(depth)).sum())} pixels"
    if not fg.any():
        return "object out of frame (no foreground pixels)"
    border = np.concatenate([fg[0], fg[-1], fg[:, 0], fg[:, -1]])
    if border.any():
        return f"object cut off at the image border ({int(border.sum())} border pixels)"
    return None
