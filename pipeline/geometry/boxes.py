"""Oriented boxes in GAPartNet corner order (GAPART.md §1)."""

from __future__ import annotations

import numpy as np

from pipeline.assets.model import box_pose

SIGNS = np.array([[-1, 1, 1], [1, 1, 1], [1, -1, 1], [-1, -1, 1], [-1, 1, -1], [1, 1, -1], [1, -1, -1], [-1, -1, -1]],
                 dtype=np.float64)
"""corner i = t + R @ (SIGNS[i] * S / 2)"""


def box_corners(R: np.ndarray, t: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(8,3) corners of the box with rotation R (3,3), centre t (3,) and sizes (3,), GAPartNet order."""
    return (SIGNS * np.asarray(size, float) / 2) @ np.asarray(R, float).T + np.asarray(t, float)


def transform_box(T: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(8,3) corners moved by a (4,4) rigid transform (order kept)."""
    return np.asarray(corners, float) @ T[:3, :3].T + T[:3, 3]


def points_in_box(points: np.ndarray, R: np.ndarray, t: np.ndarray, size: np.ndarray, tol: float = 0.0
                  ) -> np.ndarray:
    """(N,) bool: inside the box grown by `tol` (metres) on every side."""
    local = (np.asarray(points, float) - t) @ R
    return np.all(np.abs(local) <= np.asarray(size) / 2 + tol, axis=1)


__all__ = ["SIGNS", "box_corners", "box_pose", "points_in_box", "transform_box"]
