"""Oriented boxes in GAPartNet corner order (docs/conventions.md §2) and right-handed frames: pure math, any length unit.

Corner order: (-x,+y,+z) (+x,+y,+z) (+x,-y,+z) (-x,-y,+z) (-x,+y,-z) (+x,+y,-z) (+x,-y,-z) (-x,-y,-z), i.e. corner
i = t + R @ (SIGNS[i] * S / 2) for a box with rotation R (3,3, its axes as columns), centre t (3,) and sizes S (3,).
"""

from __future__ import annotations

import numpy as np

SIGNS = np.array([[-1, 1, 1], [1, 1, 1], [1, -1, 1], [-1, -1, 1], [-1, 1, -1], [1, 1, -1], [1, -1, -1], [-1, -1, -1]],
                 dtype=np.float64)
"""corner i = t + R @ (SIGNS[i] * S / 2)"""


def _array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def _points(name: str, value: object) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got {a.shape}")
    return a


def _rigid(T: object) -> np.ndarray:
    return _array("T", T, (4, 4))


def frame(x: np.ndarray | list[float], z: np.ndarray | list[float]) -> np.ndarray:
    """(3,3) right-handed frame with columns (x, y = z × x, z) from directions x (3,) and z (3,) (any length, unit
    free; normalised here); x and z must be orthogonal."""
    xa, za = _array("x", x, (3,)), _array("z", z, (3,))
    xa, za = xa / np.linalg.norm(xa), za / np.linalg.norm(za)
    if abs(float(xa @ za)) > 1e-9:
        raise ValueError("frame axes must be orthogonal")
    return np.stack([xa, np.cross(za, xa), za], axis=1)


def frame_xy(x: np.ndarray | list[float], y: np.ndarray | list[float]) -> np.ndarray:
    """(3,3) right-handed frame with columns (x, y, z = x × y) from directions x (3,) and y (3,) (normalised here);
    x and y must be orthogonal."""
    xa, ya = _array("x", x, (3,)), _array("y", y, (3,))
    xa, ya = xa / np.linalg.norm(xa), ya / np.linalg.norm(ya)
    if abs(float(xa @ ya)) > 1e-9:
        raise ValueError("frame axes must be orthogonal")
    return np.stack([xa, ya, np.cross(xa, ya)], axis=1)


def tight_box(vertices: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(8,3) corners, GAPartNet order, of the tightest box with axes `R` (3,3, orthonormal columns) around
    `vertices` (V,3), V >= 1. Corners are in the frame and unit of `vertices` (metres in this project)."""
    v = _points("vertices", vertices)
    if len(v) == 0:
        raise ValueError("tight_box needs at least one vertex")
    Ra = _array("R", R, (3, 3))
    local = v @ Ra
    lo, hi = local.min(0), local.max(0)
    sx = np.array([lo[0], hi[0], hi[0], lo[0], lo[0], hi[0], hi[0], lo[0]])
    sy = np.array([hi[1], hi[1], lo[1], lo[1], hi[1], hi[1], lo[1], lo[1]])
    sz = np.array([hi[2], hi[2], hi[2], hi[2], lo[2], lo[2], lo[2], lo[2]])
    return np.stack([sx, sy, sz], 1) @ Ra.T


def box_pose(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From (8,3) GAPartNet-order corners: rotation R (3,3, columns x̂ ŷ ẑ), centre t (3,) and sizes S (3,), in the
    corners' frame and unit (metres here).

    x̂ = c1 - c0, ŷ = c1 - c2, ẑ = c0 - c4 (docs/conventions.md §2). Raises ValueError for another shape or a zero-length side.
    """
    c = np.asarray(corners, dtype=np.float64)
    if c.shape != (8, 3):
        raise ValueError(f"a box has 8x3 corners, got {c.shape}")
    ex, ey, ez = c[1] - c[0], c[1] - c[2], c[0] - c[4]
    S = np.array([np.linalg.norm(ex), np.linalg.norm(ey), np.linalg.norm(ez)])
    if np.any(S < 1e-9):
        raise ValueError("degenerate box (a zero-length side)")
    R = np.stack([ex / S[0], ey / S[1], ez / S[2]], axis=1)
    return R, c.mean(0), S


def box_corners(R: np.ndarray, t: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(8,3) corners, GAPartNet order, of the box with rotation R (3,3), centre t (3,) and sizes (3,) (one unit)."""
    return (SIGNS * _array("size", size, (3,)) / 2) @ _array("R", R, (3, 3)).T + _array("t", t, (3,))


def transform_box(T: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(8,3) corners moved by a (4,4) rigid transform T (new frame <- old frame, same length unit); order kept."""
    Ta = _rigid(T)
    return _array("corners", corners, (8, 3)) @ Ta[:3, :3].T + Ta[:3, 3]


def points_in_box(points: np.ndarray, R: np.ndarray, t: np.ndarray, size: np.ndarray, tol: float = 0.0
                  ) -> np.ndarray:
    """(N,) bool: which of the (N,3) points lie inside the box (R (3,3), centre t (3,), sizes (3,)) grown by `tol`
    on every side; points, box and tol in one frame and unit (metres)."""
    local = (_points("points", points) - _array("t", t, (3,))) @ _array("R", R, (3, 3))
    return np.all(np.abs(local) <= _array("size", size, (3,)) / 2 + tol, axis=1)


__all__ = ["SIGNS", "box_corners", "box_pose", "frame", "frame_xy", "points_in_box", "tight_box", "transform_box"]
