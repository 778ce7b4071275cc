"""Where an episode puts the object (docs/conventions.md §11): the target part in front of the arm, within reach.

The arm's base is at the world origin facing +x. The object keeps its size (GAPartNet-format objects are in metres)
unless its bounding-box diagonal exceeds `MAX_DIAGONAL`, or the target part's swing radius (the farthest corner of
its box from its hinge axis) exceeds the task's `TaskSpec.max_swing_radius` (a door whose free edge would sweep an arc larger
than the arm can follow: a room door, a refrigerator's full-height door), in which case it is scaled down to the
smaller of the two limits (`object_scale`, `swing_scale`). It is turned about
the world z axis so that the target part's outward direction (`outward`: the drawer's pull direction, the door's,
button's and handle's +ẑ) points at the arm (world −x), as far as that direction is horizontal (for a direction within
`VERTICAL_COS` of vertical, e.g. a button on top, the part's side of the object is turned towards the arm), then moved so that the part's grasp
point lands on the task's `reach_point` (higher for a grasp approached with the hand level); where the object would then come closer to the arm's base than
`CLEARANCE_X` (along x, e.g. a large object with a button on its top), it is moved away along +x until it does not
(the target may then be out of reach: the episode reports it). The root link is fixed there; no floor is needed.
"""

from __future__ import annotations

import numpy as np

from pipeline.manipulation.task_spec import task_spec

MAX_DIAGONAL = 2.0
"""metres: larger objects are scaled down to this diagonal"""
VERTICAL_COS = 0.9
"""an outward direction with |z| above this is treated as vertical (no turn)"""
LEVEL_COS = 0.5
"""an approach direction with |z| at most this (within 60 degrees of level) gets `FRONT_HEIGHT`"""
FRONT_HEIGHT = 0.65
"""metres: the height of a reach point for a grasp approached with the hand near level. The Panda holds its hand level, pointing away
from its base, over x = 0.3-0.8 m only at about 0.55-0.75 m above its base (lower, joint 6 reaches its limit
before the hand is level; checked with `Franka.ik_goals`)"""


def reach_point(task: str, approach: np.ndarray) -> np.ndarray:
    """(3,) world reach point of `task` (`TaskSpec.reach_point`) for a grasp approached along `approach` (3,) (any
    frame turned about z only: only its verticality matters): at `FRONT_HEIGHT` when the hand is within
    `LEVEL_COS` of level."""
    d = np.asarray(approach, np.float64) / np.linalg.norm(approach)
    p = np.array(task_spec(task).reach_point, np.float64)
    if abs(d[2]) <= LEVEL_COS:
        p[2] = FRONT_HEIGHT
    return p


CLEARANCE_X = 0.32
"""metres: no part of the object nearer the arm's base (x) than this (the folded arm reaches x = 0.28)"""


def off_axis(points: np.ndarray, axis: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(n,3) the offsets of `points` (n,3) from their feet on the line through `origin` (3,) along `axis` (3,)
    (one frame, metres): perpendicular to the axis."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    d = np.asarray(points, np.float64) - np.asarray(origin, np.float64)
    return d - np.outer(d @ a, a)


def swing_scale(task: str, corners: np.ndarray, axis: np.ndarray, origin: np.ndarray) -> float:
    """Scale factor that brings the part's swing radius within `TaskSpec.max_swing_radius`: 1 for a task without a
    limit or a part within it. corners (8,3) the part's box corners, axis (3,) and origin (3,) its hinge line, all
    in one frame (metres)."""
    limit = task_spec(task).max_swing_radius
    if limit is None:
        return 1.0
    radius = float(np.linalg.norm(off_axis(corners, axis, origin), axis=1).max())
    return 1.0 if radius <= limit else limit / radius


def object_scale(extent: np.ndarray) -> float:
    """Scale factor of an object whose axis-aligned extent is `extent` (3,) metres: 1, or MAX_DIAGONAL / diagonal."""
    diag = float(np.linalg.norm(extent))
    return 1.0 if diag <= MAX_DIAGONAL else MAX_DIAGONAL / diag


def yaw_towards_arm(outward: np.ndarray, offset: np.ndarray | None = None) -> float:
    """Rotation (radians) about world z that turns the horizontal part of `outward` (3,) to world −x. When
    `outward` is (near) vertical: the rotation that turns the horizontal part of `offset` (3,) (the part's offset
    from the object's centre) to −x, so the part is on the arm's side; 0 without an offset (or one within 1 cm
    of the centre)."""
    d = np.asarray(outward, np.float64)
    d = d / np.linalg.norm(d)
    if abs(d[2]) > VERTICAL_COS:
        if offset is None or float(np.hypot(offset[0], offset[1])) < 0.01:
            return 0.0
        d = np.asarray(offset, np.float64)
    return float(np.arctan2(0.0, -1.0) - np.arctan2(d[1], d[0]))


def rot_z(angle: float) -> np.ndarray:
    """(3,3) rotation by `angle` radians about z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def placement(grasp_point: np.ndarray, outward: np.ndarray, scale: float, reach_point: np.ndarray,
              centre: np.ndarray | None = None) -> np.ndarray:
    """(4,4) world pose of the object's root frame. grasp_point (3,), outward (3,) and the object's centre (3,)
    are in the object frame (metres, before scaling); the scaled, turned object (`yaw_towards_arm`) has its grasp
    point at reach_point (3,) world metres."""
    offset = None if centre is None else np.asarray(grasp_point, np.float64) - np.asarray(centre, np.float64)
    R = rot_z(yaw_towards_arm(outward, offset))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(reach_point, np.float64) - R @ (scale * np.asarray(grasp_point, np.float64))
    return T


def keep_clear(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """T (4,4) moved along +x so that the object's points (M,3) (object frame, scaled, metres) all lie at world
    x >= CLEARANCE_X."""
    x = (np.asarray(points, np.float64) @ T[:3, :3].T + T[:3, 3])[:, 0]
    out = np.array(T, np.float64)
    out[0, 3] += max(0.0, CLEARANCE_X - float(x.min()))
    return out
