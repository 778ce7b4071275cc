"""NPCS (docs/conventions.md §8): npcs = Rᵀ (p − T) / ‖S‖, the box diagonal as the scale, so every value lies in ±0.5."""

from __future__ import annotations

import numpy as np


def npcs(points: np.ndarray, R: np.ndarray, t: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(N,3) points (metres, same frame as the box) -> (N,3) NPCS for a box with rotation R (3,3, part axes as
    columns), centre t (3,) metres and sizes (3,) metres."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {p.shape}")
    scale = float(np.linalg.norm(size))
    if scale <= 0:
        raise ValueError("box size must be positive")
    return (p - np.asarray(t, float)) @ np.asarray(R, float) / scale


def npcs_to_points(coords: np.ndarray, R: np.ndarray, t: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Inverse of `npcs`: (N,3) NPCS and a box (R (3,3), centre t (3,) metres, sizes (3,) metres) -> (N,3) points in
    the box's frame (metres)."""
    if np.ndim(coords) != 2 or np.shape(coords)[1] != 3:
        raise ValueError(f"coords must be (N, 3), got {np.shape(coords)}")
    return np.asarray(coords, float) * float(np.linalg.norm(size)) @ np.asarray(R, float).T + np.asarray(t, float)
