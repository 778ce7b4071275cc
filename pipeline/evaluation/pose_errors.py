"""Part pose errors (docs/conventions.md §9, "Part pose"): rotation error over the class's symmetry group, 3D IoU
of oriented boxes, and joint errors. Rotations R (3,3) hold the part axes as columns (part -> frame); boxes are
(R, t (3,), S (3,)) in one metric frame."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

from pipeline.assets.taxonomy import symmetry_group


def rotation_angle(R1: np.ndarray, R2: np.ndarray) -> float:
    """Degrees of the rotation between R1 and R2 (3,3): arccos((tr(R1 R2ᵀ) − 1) / 2), the argument clipped."""
    c = (np.trace(np.asarray(R1, float) @ np.asarray(R2, float).T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def rotation_error(R_pred: np.ndarray, R_gt: np.ndarray, part_class: int | str) -> float:
    """Degrees between a predicted and a true part rotation, minimised over the class's symmetry group: the
    minimum over G of the angle between R_pred·G and R_gt (part_class 1-9 or its name)."""
    return min(rotation_angle(np.asarray(R_pred, float) @ G, R_gt) for G in symmetry_group(part_class))


def _halfspaces(R: np.ndarray, t: np.ndarray, S: np.ndarray) -> np.ndarray:
    """(6,4) rows [a, b] with a·x + b ≤ 0 inside the box (scipy's HalfspaceIntersection layout)."""
    rows = []
    for k in range(3):
        a = R[:, k]
        rows.append(np.r_[a, -(a @ t) - S[k] / 2])
        rows.append(np.r_[-a, (a @ t) - S[k] / 2])
    return np.asarray(rows)


def box_iou_3d(box1: tuple[np.ndarray, np.ndarray, np.ndarray], box2: tuple[np.ndarray, np.ndarray, np.ndarray]
               ) -> float:
    """Volume IoU of two oriented boxes (R, t, S): the intersection is the convex polytope of their 12 half-spaces,
    found from an interior point (the Chebyshev centre, by linear programming) and measured by its convex hull."""
    b1 = tuple(np.asarray(x, np.float64) for x in box1)
    b2 = tuple(np.asarray(x, np.float64) for x in box2)
    v1, v2 = float(np.prod(b1[2])), float(np.prod(b2[2]))
    if v1 <= 0 or v2 <= 0:
        return 0.0
    hs = np.vstack([_halfspaces(*b1), _halfspaces(*b2)])
    A, b = hs[:, :3], -hs[:, 3]
    norms = np.linalg.norm(A, axis=1)
    # maximise r subject to A x + r |a| <= b: the largest ball inside both boxes
    res = linprog(c=np.r_[0, 0, 0, -1.0], A_ub=np.c_[A, norms], b_ub=b, bounds=[(None, None)] * 3 + [(0, None)],
                  method="highs")
    scale = float(min(b1[2].min(), b2[2].min()))
    if not res.success or res.x[3] <= 1e-9 * scale:
        return 0.0
    try:
        pts = HalfspaceIntersection(hs, res.x[:3]).intersections
        inter = float(ConvexHull(pts).volume)
    except Exception:  # noqa: BLE001 - qhull fails only on a degenerate (flat) intersection: no volume
        return 0.0
    return inter / (v1 + v2 - inter)


def axis_angle_error(axis_pred: np.ndarray, axis_gt: np.ndarray) -> float:
    """Degrees between two joint axes (3,), directions included (positive motion opens the part)."""
    a, b = np.asarray(axis_pred, float), np.asarray(axis_gt, float)
    c = a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def line_distance(o1: np.ndarray, a1: np.ndarray, o2: np.ndarray, a2: np.ndarray) -> float:
    """The distance between the lines o1 + s·a1 and o2 + s·a2 (3,) (parallel lines: their separation)."""
    o1, a1, o2, a2 = (np.asarray(x, float) for x in (o1, a1, o2, a2))
    n = np.cross(a1, a2)
    d = o2 - o1
    if np.linalg.norm(n) < 1e-9 * np.linalg.norm(a1) * np.linalg.norm(a2):
        u = a1 / np.linalg.norm(a1)
        return float(np.linalg.norm(d - (d @ u) * u))
    return float(abs(d @ n) / np.linalg.norm(n))
