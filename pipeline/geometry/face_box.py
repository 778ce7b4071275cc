"""A part box corrected by the face the camera sees of it (docs/conventions.md §9, "Face fit").

A door or a drawer front is mostly seen as one flat face. Its predicted NPCS, fitted by RANSAC-Umeyama
(`pipeline.geometry.similarity`), turns a thin box by tens of degrees and moves it by centimetres, but the observed
points themselves say where the face is. `fit_face` corrects a box (R, t, size) by its observed points P (N,3),
when they lie on a plane:
1. the box axis nearest the points' least-spread direction n (signed as the box's) is turned onto it;
2. about n, the two in-face axes are turned (by at most `MAX_SPIN`) to the orientation whose robust bounding
   rectangle of the points (the `EDGE_QUANTILE` to 1 − `EDGE_QUANTILE` range along each axis) has the least area:
   the face's own edges;
3. the box is moved so its face nearest the viewpoint lies on the points (their median height along n), its
   depth behind the face kept (or given: `depth`); in the face it becomes the rectangle (`in_face` "rectangle":
   the face is seen whole), or it keeps its centre and size, moved and grown no more than it takes to contain the
   rectangle ("contain": an occluded face's rectangle is only a part of it).
Frames and units are the caller's (camera metres in `pipeline.evaluation.inference.fit_pose`). A box whose points
are too few or not planar comes back unchanged, with `applied` False.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

MIN_POINTS = 30
PLANAR = 0.15
"""the points are a face when their least spread is below this fraction of the middle one (standard deviations)"""
EDGE_QUANTILE = 0.01
"""the share of the points left outside the face rectangle at each edge (stray points of a neighbour)"""
MAX_SPIN = np.radians(45.0)
SPIN_STEPS = 91
"""orientations tried about the normal, evenly over [-MAX_SPIN, MAX_SPIN]"""
IN_FACE = ("rectangle", "contain")


@dataclass
class FaceFit:
    """A corrected box: R (3,3) axes as columns, t (3,) centre, size (3,) edge lengths (the caller's units);
    `applied`: whether the points corrected it; `normal_axis` the box column that is the face normal (-1: none)."""

    R: np.ndarray
    t: np.ndarray
    size: np.ndarray
    applied: bool
    normal_axis: int = -1


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(axis * angle).as_matrix()


def turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,3) the smallest rotation taking unit vector a (3,) to unit vector b (3,)."""
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.clip(a @ b, -1.0, 1.0))
    return np.eye(3) if s < 1e-12 else _rot(axis / s, float(np.arctan2(s, c)))


def least_spread(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3,) the direction of least spread of points (N,3) and (3,) the singular values of the centred points."""
    _, s, vt = np.linalg.svd(points - points.mean(0), full_matrices=False)
    return vt[2], s


def is_planar(s: np.ndarray) -> bool:
    """Whether points with singular values s (3,) (`least_spread`) lie on a plane (`PLANAR`)."""
    return bool(s[1] > 0 and s[2] / s[1] < PLANAR)


def face_normal(points: np.ndarray, viewpoint: np.ndarray) -> np.ndarray | None:
    """(3,) unit normal of points (N,3) that lie on a plane (`PLANAR`), pointing to `viewpoint` (3,); else None."""
    if len(points) < MIN_POINTS:
        return None
    n, s = least_spread(points)
    if not is_planar(s):
        return None
    return n if n @ (viewpoint - points.mean(0)) >= 0 else -n


def _area(u: np.ndarray, v: np.ndarray, th: float) -> float:
    c, s = np.cos(th), np.sin(th)
    a, b = c * u + s * v, -s * u + c * v
    q = (EDGE_QUANTILE, 1 - EDGE_QUANTILE)
    return float(np.ptp(np.quantile(a, q)) * np.ptp(np.quantile(b, q)))


def rectangle_spin(u: np.ndarray, v: np.ndarray, max_spin: float = MAX_SPIN, steps: int = SPIN_STEPS) -> float:
    """Radians θ in [-max_spin, max_spin] whose in-plane axes (cos θ·u + sin θ·v, −sin θ·u + cos θ·v) give the
    least-area robust rectangle of the 2-D points whose coordinates along the current axes are u, v (N,) each:
    the best of `steps` even angles, then of `steps` over the step around it."""
    grid = np.linspace(-max_spin, max_spin, steps)
    best = float(grid[int(np.argmin([_area(u, v, th) for th in grid]))])
    step = grid[1] - grid[0] if steps > 1 else 0.0
    fine = np.clip(np.linspace(best - step, best + step, steps), -max_spin, max_spin)
    return float(fine[int(np.argmin([_area(u, v, th) for th in fine]))])


def fit_face(points: np.ndarray, R: np.ndarray, t: np.ndarray, size: np.ndarray, viewpoint: np.ndarray,
             in_face: str = "rectangle", depth: Callable[[np.ndarray, int], float] | None = None) -> FaceFit:
    """The box (R (3,3), t (3,), size (3,)) corrected by its observed points (N,3) seen from `viewpoint` (3,)
    (the module's steps 1-3). `depth(R_new, k)`: the box's size along its column k (the normal) in the corrected
    frame (a face's points say nothing of it; `fit_pose` reads it off the predicted NPCS turned into that frame);
    None keeps `size[k]`."""
    if in_face not in IN_FACE:
        raise ValueError(f"in_face must be one of {IN_FACE}, got {in_face!r}")
    P = np.asarray(points, np.float64)
    R, t, size = np.asarray(R, np.float64), np.asarray(t, np.float64), np.asarray(size, np.float64)
    n = face_normal(P, np.asarray(viewpoint, np.float64))
    if n is None:
        return FaceFit(R.copy(), t.copy(), size.copy(), False)
    k = int(np.argmax(np.abs(R.T @ n)))
    sign = 1.0 if R[:, k] @ n >= 0 else -1.0
    R1 = turn(sign * R[:, k], n) @ R  # axis k now along ±n
    i, j = (a for a in range(3) if a != k)
    u, v = P @ R1[:, i], P @ R1[:, j]
    spin_axis = np.cross(R1[:, i], R1[:, j])  # turns axis i towards axis j, as `rectangle_spin` measures
    R1 = _rot(spin_axis, rectangle_spin(u, v)) @ R1
    lo_hi = [np.quantile(P @ R1[:, a], (EDGE_QUANTILE, 1 - EDGE_QUANTILE)) for a in (i, j)]
    new_size = size.copy()
    centre = np.zeros(3)
    for a, (lo, hi) in zip((i, j), lo_hi, strict=True):
        if in_face == "rectangle":
            new_size[a], c = hi - lo, (lo + hi) / 2
        else:
            new_size[a] = max(size[a], hi - lo)
            c = float(np.clip(t @ R1[:, a], hi - new_size[a] / 2, lo + new_size[a] / 2))
        centre += R1[:, a] * c
    if depth is not None:
        new_size[k] = float(depth(R1, k))
    face = float(np.median(P @ n))
    centre += n * (face - new_size[k] / 2)  # the seen face is the one towards the viewpoint; the depth stays
    return FaceFit(R1, centre, new_size, True, k)
