"""Estimates refined by what the camera sees (docs/conventions.md §11): the observed points of a part correct its
estimated box before a policy plans on it, so a pose a few centimetres or degrees off still puts the fingers on
the part.

A `Box` may carry `points` (N,3), world metres: the observed points of that part (the oracle: the observation's
pixels of the part's link; a network: its predicted instance's points). `refine` then, with enough points:
1. turns the box so its outward axis (the face the arm meets) is the observed face's normal (the least-variance
   direction of the points, when they are planar, refitted on the points near the outer face), signed as the
   estimate's;
2. turns it about that axis so the in-face axis nearest the vertical is vertical, when it is within
   `VERTICAL_SNAP` of it (objects stand upright on the ground: the robot knows gravity);
3. moves it along the outward axis so its outer face is at the observed surface (`FACE_QUANTILE` of the points'
   heights), and, along each in-face axis at most `SMALL_PART` long (a button both ways, a bar handle across its
   bar), to the points' centroid.
Corrections below `MIN_TURN` / `MIN_MOVE` are not made.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.geometry.camera import backproject
from pipeline.geometry.face_box import is_planar, least_spread, rectangle_spin, turn
from pipeline.manipulation.episode_scene import Observation
from pipeline.manipulation.policies import upright_angle
from pipeline.manipulation.targets import Box

MIN_POINTS = 8
VERTICAL_SNAP = np.radians(20.0)
FACE_QUANTILE = 0.9
FACE_BAND = 0.01
"""metres: the points this close to the outer face are the face (`face_normal`'s second fit)"""
MIN_TURN, MIN_MOVE = np.radians(1.0), 0.003
"""corrections smaller than these (radians, metres) are not made: an estimate that is already right stays as it is"""
SMALL_PART = 0.15
"""metres: along an in-face axis no longer than this a part is centred on its observed points (a button, a handle
across its bar); along longer ones (doors, drawer fronts, a bar's length) it keeps its estimated centre, which
occlusion would bias"""


def link_points(obs: Observation, links: Sequence[str]) -> dict[str, np.ndarray]:
    """link name -> (N,3) world points of the observation's pixels of that link (`obs.link_seg` indexes `links`)."""
    cam = backproject(obs.depth, obs.K)
    R, t = obs.cam2world[:3, :3], obs.cam2world[:3, 3]
    out = {}
    for i in np.unique(obs.link_seg[(obs.link_seg >= 0) & (obs.depth > 0)]):
        sel = (obs.link_seg == i) & (obs.depth > 0)
        out[links[int(i)]] = cam[sel] @ R.T + t
    return out


SCENE_GRID = 200
"""pixels across: `scene_points` keeps about this many per image side"""


def scene_points(obs: Observation) -> np.ndarray:
    """(M,3) world points (metres) of the observed pixels with a depth, on a grid of about `SCENE_GRID` per side
    (every pixel of a small picture): what the camera saw around the part, which the hand must clear
    (`policies.hand_clearance`)."""
    stride = max(1, max(obs.depth.shape) // SCENE_GRID)
    d = obs.depth[::stride, ::stride]
    K = obs.K.copy()
    K[:2] /= stride  # the subsampled image's intrinsics (pixel centres stay centred to within a pixel)
    cam = backproject(d, K)[d > 0]
    return cam @ obs.cam2world[:3, :3].T + obs.cam2world[:3, 3]


def face_normal(points: np.ndarray, toward: np.ndarray) -> np.ndarray | None:
    """(3,) unit normal, signed along `toward` (3,), of the outer face of points (N,3) that lie on a face
    (`face_box.PLANAR`), else None. The fit is repeated on the points within `FACE_BAND` of the outer face, so the
    part's visible sides (a thick door's edge) do not tilt it."""
    if len(points) < MIN_POINTS:
        return None
    n, s = least_spread(points)
    if not is_planar(s):
        return None
    for _ in range(2):
        n = n if n @ toward >= 0 else -n
        h = points @ n
        front = points[h >= np.quantile(h, FACE_QUANTILE) - FACE_BAND]
        if len(front) < MIN_POINTS:
            break
        n, _ = least_spread(front)
    return n if n @ toward >= 0 else -n


def refine(box: Box, direction: np.ndarray, turn_to_face: bool = True) -> Box:
    """`box` (world) corrected by its observed `points` (the module's steps 1-3; step 1 only with `turn_to_face`:
    not for a handle, whose points are a bar, not a face); `direction` (3,): roughly where the face the arm meets
    looks (the box column most aligned with it, signed, is the outward axis; the box's own axes keep their
    meaning, which the joint recipes read). Unchanged without enough points."""
    pts = box.points
    if pts is None or len(pts) < MIN_POINTS:
        return box
    R = box.R.copy()
    k_out = int(np.argmax(np.abs(R.T @ direction)))
    sign = 1.0 if R[:, k_out] @ direction >= 0 else -1.0
    n = face_normal(pts, sign * R[:, k_out]) if turn_to_face else None
    if n is not None and np.arccos(np.clip(n @ (sign * R[:, k_out]), -1.0, 1.0)) > MIN_TURN:
        R = turn(sign * R[:, k_out], n) @ R
    up = np.array([0.0, 0.0, 1.0])
    a = sign * R[:, k_out]
    others = [k for k in range(3) if k != k_out]
    k = max(others, key=lambda j: abs(R[:, j] @ up))
    in_face_up = up - (up @ a) * a
    if np.linalg.norm(in_face_up) > 0.5:  # a face that stands up: its vertical lies in it
        target = in_face_up / np.linalg.norm(in_face_up) * np.sign(R[:, k] @ up)
        if MIN_TURN < np.arccos(np.clip(R[:, k] @ target, -1.0, 1.0)) <= VERTICAL_SNAP:
            R = turn(R[:, k], target) @ R
    a = sign * R[:, k_out]
    t = box.t.copy()
    face = np.quantile(pts @ a, FACE_QUANTILE) - box.size[k_out] / 2 - box.t @ a
    if abs(face) > MIN_MOVE:
        t = t + a * face
    centre = pts.mean(0) - t
    across = sum((centre @ R[:, j]) * R[:, j] for j in others if box.size[j] <= SMALL_PART)
    if np.linalg.norm(across) > MIN_MOVE:  # along each narrow in-face axis: a bar handle across its bar
        t = t + across
    return Box(R, t, box.size.copy(), pts)


def align_to(box: Box, frame: np.ndarray, max_angle: float = VERTICAL_SNAP) -> Box:
    """`box` turned onto the axes of `frame` (3,3) (a part's refined box, which a handle mounted on it shares): its
    rotation replaced by the signed permutation of `frame`'s columns nearest its own, when that is a rotation at
    most `max_angle` radians away (and more than `MIN_TURN`); else unchanged. Centre, size and points are kept."""
    R = np.asarray(box.R, np.float64)
    dots = frame.T @ R  # (part axis, box axis)
    perm = np.argmax(np.abs(dots), axis=0)
    if len(set(perm.tolist())) < 3:
        return box
    snapped = frame[:, perm] * np.sign(dots[perm, np.arange(3)])
    if np.linalg.det(snapped) < 0:
        return box
    angle = float(np.arccos(np.clip((np.trace(snapped.T @ R) - 1) / 2, -1.0, 1.0)))
    if not MIN_TURN < angle <= max_angle:
        return box
    return Box(snapped, box.t.copy(), box.size.copy(), box.points)


BAR_BAND = 0.015
"""metres: the points this close to the top of a hinge handle (along its legs, +z) are its bar"""
BAR_ACROSS = 0.01
"""metres: a hinge handle's grip is moved across to its bar's observed points only when they are farther off than
this (the points are the bar's visible side, a few millimetres off its centre)"""


def _aligned(v: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return v if v @ ref >= 0 else -v


U_BINS = 10
"""bins along a side of a hinge handle's rectangle in which `u_frame` counts the points near that side"""
U_BAND = 0.15
"""the points within this share of the rectangle's extent of one of its sides are that side's"""
U_SIDES = 0.3
"""`u_frame` tells the bar's side from the open one when its band fills at least this share more of its bins"""
U_LIFT = 0.1
"""otherwise the bar's side is the upper one when the axis across the bar rises at least this much (its z)"""


def _fill(h: np.ndarray, along: np.ndarray, sign: float) -> float:
    """The share of `U_BINS` bins along a rectangle side that the points (coordinates h across it, `along` it)
    within `U_BAND` of the side at `sign` (+1: the high end of h) fill."""
    lo, hi = np.quantile(h, (0.01, 0.99))
    near = h >= hi - U_BAND * (hi - lo) if sign > 0 else h <= lo + U_BAND * (hi - lo)
    a0, a1 = np.quantile(along, (0.01, 0.99))
    bins = np.clip(((along[near] - a0) / max(a1 - a0, 1e-9) * U_BINS).astype(int), 0, U_BINS - 1)
    return len(np.unique(bins)) / U_BINS


def u_frame(points: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """(3,3) a hinge handle's axes from its observed points (N,3) when they show its U (world metres): y the
    normal of its plane (signed as R's column 1); x along the longer side of the points' least-area rectangle in
    that plane (a bail is wider than it is tall: the bar); z across it towards the bar, the side whose band of
    points fills more `U_BINS` (the bar, against the legs' two ends at the pivots) by at least `U_SIDES`, else the
    upper side when that axis is at least `U_LIFT` off the horizontal (an episode starts with the bail lying at the
    end of its range, its bar a little above its pivots: `start_state`); x signed so that the upright is a turn of
    at most π about it (`policies.upright_angle`: the bar lifted from the side it lies on). None when the points
    are no plane (`face_box.PLANAR`) or the side stays open: the estimate's axes stand. The NPCS of a U is
    ambiguous (a bar on legs seen as legs on a bar), which its shape settles."""
    if len(points) < MIN_POINTS:
        return None
    normal, s = least_spread(points)
    if not is_planar(s):
        return None
    y = _aligned(normal, R[:, 1])
    e1 = R[:, 0] - (R[:, 0] @ y) * y
    if np.linalg.norm(e1) < 1e-6:
        return None
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(y, e1)
    th = rectangle_spin(points @ e1, points @ e2)
    e1, e2 = np.cos(th) * e1 + np.sin(th) * e2, -np.sin(th) * e1 + np.cos(th) * e2
    h1, h2 = points @ e1, points @ e2
    if np.ptp(np.quantile(h1, (0.01, 0.99))) < np.ptp(np.quantile(h2, (0.01, 0.99))):
        e1, e2, h1, h2 = e2, e1, h2, h1
    up_fill, down_fill = _fill(h2, h1, 1.0), _fill(h2, h1, -1.0)
    if abs(up_fill - down_fill) >= U_SIDES:
        z = e2 if up_fill > down_fill else -e2
    elif abs(e2[2]) >= U_LIFT:
        z = e2 if e2[2] > 0 else -e2
    else:
        return None
    x = np.cross(y, z)
    out = np.stack([x, np.cross(z, x), z], axis=1)
    if upright_angle(Box(out, np.zeros(3), np.ones(3)), x) > np.pi:
        out = out @ np.diag([-1.0, -1.0, 1.0])  # the same U, x (and y) the other way round
    return out


def refine_bar(box: Box) -> Box:
    """A hinge handle's box (world; bar along x at the +z face, legs along z) corrected by its observed `points`:
    first its axes, centre and extent in its plane by the U they show (`u_frame`, when they do), then the
    handle's plane from all of them (its normal is y), the bar's direction from the points at its top (`BAR_BAND`
    along z: x), and the box moved so its +z face is at the bar's observed top and, when farther off than
    `BAR_ACROSS`, its grip point (5 mm inside the +z face, as the policy grasps it) over the bar's points.
    Unchanged without enough points or a planar handle."""
    pts = box.points
    if pts is None or len(pts) < MIN_POINTS:
        return box
    shaped = u_frame(pts, box.R)
    if shaped is not None:  # the U's axes, its rectangle's centre and extent in its plane, the estimate's thickness
        lo, hi = np.quantile(pts @ shaped, (0.01, 0.99), axis=0)
        thick = float(np.min(box.size))
        size = np.array([hi[0] - lo[0] + thick, thick, hi[2] - lo[2] + thick])
        box = Box(shaped, shaped @ np.array([(lo[0] + hi[0]) / 2, float(np.mean(pts @ shaped[:, 1])),
                                             (lo[2] + hi[2]) / 2]), size, pts)
    normal, s = least_spread(pts)
    if not is_planar(s):
        return box
    y = _aligned(normal, box.R[:, 1])
    z = box.R[:, 2] - (box.R[:, 2] @ y) * y
    z /= np.linalg.norm(z)
    for _ in range(3):  # the bar's points by the current z, the bar's direction from them, z again from that
        h = pts @ z
        top = pts[h >= np.quantile(h, FACE_QUANTILE) - BAR_BAND]
        if len(top) < MIN_POINTS:
            return box
        _, _, vt = np.linalg.svd(top - top.mean(0), full_matrices=False)
        x = vt[0] - (vt[0] @ y) * y
        x = _aligned(x / np.linalg.norm(x), box.R[:, 0])
        z = np.cross(x, y)
    R = np.stack([x, y, z], axis=1)
    if np.arccos(np.clip((np.trace(box.R.T @ R) - 1) / 2, -1.0, 1.0)) <= MIN_TURN:
        R = box.R
    z = R[:, 2]
    t = box.t.copy()
    face = np.quantile(pts @ z, FACE_QUANTILE) - (t @ z + box.size[2] / 2)  # the bar's top against the box's
    if abs(face) > MIN_MOVE:
        t = t + face * z
    across = top.mean(0) - (t + z * (box.size[2] / 2 - 0.005))
    across = across - (across @ z) * z
    if np.linalg.norm(across) > BAR_ACROSS:  # the visible side of a bar is not its centre: only a gross miss
        t = t + across
    return Box(R, t, box.size.copy(), pts)
