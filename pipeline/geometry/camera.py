"""Pinhole cameras in OpenCV axes (x right, y down, z forward): intrinsics, back-projection, projection."""

from __future__ import annotations

import numpy as np


def intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    """(3,3) K for a pinhole camera with vertical field of view `fovy_deg`, square pixels, principal point at the
    image centre (pixel units; pixel (row r, col c) covers [c, c+1) x [r, r+1), its centre is (c + 0.5, r + 0.5))."""
    if width <= 0 or height <= 0 or not 0 < fovy_deg < 180:
        raise ValueError(f"need a positive image size and 0 < fovy < 180 degrees, got {width}x{height}, {fovy_deg}")
    f = (height / 2.0) / np.tan(np.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Depth (H,W) metres (0 = background) and K (3,3) -> (H,W,3) points in the OpenCV camera frame, metres.

    A pixel (row r, col c) is taken at its centre (c + 0.5, r + 0.5); background pixels give (0, 0, 0)."""
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {d.shape}")
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got {K.shape}")
    h, w = d.shape
    u = np.arange(w) + 0.5
    v = np.arange(h) + 0.5
    x = (u[None, :] - K[0, 2]) / K[0, 0] * d
    y = (v[:, None] - K[1, 2]) / K[1, 1] * d
    return np.stack([x, y, d], axis=-1)


def backproject_reference(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Slow per-pixel loop with the same contract as `backproject`: depth (H,W) metres, K (3,3) -> (H,W,3) metres
    (tests compare the two)."""
    h, w = depth.shape
    Kinv = np.linalg.inv(K)
    out = np.zeros((h, w, 3))
    for r in range(h):
        for c in range(w):
            out[r, c] = Kinv @ np.array([c + 0.5, r + 0.5, 1.0]) * depth[r, c]
    return out


def project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N,3) OpenCV camera-frame points (metres, z > 0) and K (3,3) -> (N,2) continuous pixel coordinates (col, row),
    pixel units (pixel (r, c) covers [c, c+1) x [r, r+1))."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {p.shape}")
    if np.shape(K) != (3, 3):
        raise ValueError(f"K must be (3, 3), got {np.shape(K)}")
    uv = p @ K.T
    return uv[:, :2] / uv[:, 2:3]


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4,4) rigid transform T (new frame <- old frame) to (N,3) points -> (N,3), same length unit."""
    if np.shape(T) != (4, 4) or np.ndim(points) != 2 or np.shape(points)[1] != 3:
        raise ValueError(f"need T (4, 4) and points (N, 3), got {np.shape(T)} and {np.shape(points)}")
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """(4,4) cam2world in OpenCV axes (x right, y down, z forward) for a camera at `eye` (3,) looking at `target`
    (3,) (world, metres) with world `up` (3,) (default +z); `eye` and `target` must differ."""
    if np.shape(eye) != (3,) or np.shape(target) != (3,):
        raise ValueError(f"eye and target must be (3,), got {np.shape(eye)} and {np.shape(target)}")
    if not np.linalg.norm(np.asarray(target, float) - np.asarray(eye, float)) > 0:
        raise ValueError("eye and target coincide")
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight up or down
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


# SAPIEN camera entities use x forward, y left, z up; OpenCV uses x right, y down, z forward.
CV_TO_SAPIEN = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
"""columns: the SAPIEN camera axes expressed in OpenCV camera axes (R_sapien = R_cv @ CV_TO_SAPIEN)"""


def cv_to_sapien_pose(cam2world_cv: np.ndarray) -> np.ndarray:
    """OpenCV cam2world (4,4), metres -> the (4,4) pose of a SAPIEN camera entity (x forward, y left, z up)."""
    T = np.array(cam2world_cv, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"cam2world must be (4, 4), got {T.shape}")
    T[:3, :3] = T[:3, :3] @ CV_TO_SAPIEN
    return T


GL_TO_CV = np.diag([1.0, -1.0, -1.0])
"""OpenGL camera axes (x right, y up, z backward) -> OpenCV axes"""
