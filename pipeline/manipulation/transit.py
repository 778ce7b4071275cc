"""The arm's way from where it stands to a plan's ready pose (docs/conventions.md §11), in joint space and clear
of what the camera saw: the straight joint path, or one through a via pose (joint 1 turned first at the start, the
hand raised over the straight path or above the ready pose), each checked pose by pose against the observed points around the part. The arm
then follows it in physics, as it follows a plan; it is never teleported.

A pose collides when more than `COLLISION_POINTS` observed points lie inside a link's collision bounds (the
axis-aligned box of its collision shapes in its own frame) grown by `LINK_MARGIN`. The observed points are all the
arm knows of the scene (the far side of the object is not seen)."""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from pipeline.sim.franka import ARM_DOF, CONTROL_HZ, Franka
from pipeline.sim.sapien_scene import pose_matrix

log = logging.getLogger(__name__)

JOINT_SPEED = 1.2
"""rad/s: the fastest joint's speed along a transit (the Panda's limits are 2.2-2.6 rad/s)"""
CHECK_STEP = 0.05
"""radians: the largest joint change between two poses a transit is checked at"""
LINK_MARGIN = 0.01
"""metres around each link's collision bounds that observed points keep it from"""
COLLISION_POINTS = 3
"""observed points inside a link's grown bounds above which the pose collides (a stray depth pixel does not)"""
LIFT = 0.25
"""metres above the ready pose of the raised via pose"""
REACH = 1.4
"""metres from the arm's base beyond which observed points are not checked (the Panda reaches 0.855 m)"""


def link_bounds(arm: Franka) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(link index, lo (3,), hi (3,)) per link with collision shapes: the bounds of its shapes' vertices (boxes:
    their corners) in the link's own frame, metres."""
    out = []
    for i, link in enumerate(arm.links):
        pts = []
        for shape in link.get_collision_shapes():
            S = pose_matrix(shape.local_pose)
            if hasattr(shape, "vertices"):
                v = np.asarray(shape.vertices, np.float64) * np.asarray(getattr(shape, "scale", 1.0), np.float64)
            elif hasattr(shape, "half_size"):
                v = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * shape.half_size
            else:
                continue
            pts.append(v @ S[:3, :3].T + S[:3, 3])
        if pts and i != 0:  # the base link stands still at the origin: nothing observed is inside it
            p = np.concatenate(pts)
            out.append((i, p.min(0), p.max(0)))
    return out


def colliding_links(arm: Franka, qpos: np.ndarray, points: np.ndarray,
                    bounds: list[tuple[int, np.ndarray, np.ndarray]]) -> list[int]:
    """The indices of the links (of `bounds`) that more than `COLLISION_POINTS` of `points` (M,3), world metres,
    lie inside (grown by `LINK_MARGIN`) with the arm at `qpos` (9,) (forward kinematics; the arm does not move).
    The slow reference of `Obstacles.colliding`: every point against every link, O(M) a pose."""
    arm.model.compute_forward_kinematics(np.asarray(qpos, np.float64))
    root = pose_matrix(arm.robot.get_root_pose())
    hit = []
    for i, lo, hi in bounds:
        T = root @ pose_matrix(arm.model.get_link_pose(i))
        local = (points - T[:3, 3]) @ T[:3, :3]
        inside = np.all((local >= lo - LINK_MARGIN) & (local <= hi + LINK_MARGIN), axis=1)
        if int(inside.sum()) > COLLISION_POINTS:
            hit.append(i)
    return hit


class Obstacles:
    """The observed points (M,3), world metres, that a transit is checked against, indexed once (a KD-tree), so that
    a pose's check reads only the points near each link: `colliding` gives what `colliding_links` (its slow
    reference) gives. A transit checks tens of poses per candidate path against the same thousands of points; with
    every point tested at every pose, the checks were a fifth of an interaction trial's time (2.0 s of 6 trials'
    11.3 s in a profile; `make bench` compares the two per pose)."""

    def __init__(self, points: np.ndarray, bounds: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        self.points = np.asarray(points, np.float64).reshape(-1, 3)
        self.bounds = bounds
        self.tree = cKDTree(self.points) if len(self.points) else None
        half = [(hi - lo) / 2 + LINK_MARGIN for _, lo, hi in bounds]
        self.centres = [(lo + hi) / 2 for _, lo, hi in bounds]
        """each link's grown box's centre in its own frame"""
        self.radii = np.array([float(np.linalg.norm(h)) * (1 + 1e-9) + 1e-9 for h in half])
        """the radius of the sphere about that centre that holds the grown box (with room for rounding)"""

    def colliding(self, arm: Franka, qpos: np.ndarray) -> list[int]:
        """The indices of the links that more than `COLLISION_POINTS` points lie inside (grown by `LINK_MARGIN`)
        with the arm at `qpos` (9,): the points within each link's bounding sphere (`radii`), then
        `colliding_links`'s test on those alone."""
        if self.tree is None:
            return []
        arm.model.compute_forward_kinematics(np.asarray(qpos, np.float64))
        root = pose_matrix(arm.robot.get_root_pose())
        poses = [root @ pose_matrix(arm.model.get_link_pose(i)) for i, _, _ in self.bounds]
        centres = np.array([T[:3, :3] @ c + T[:3, 3] for T, c in zip(poses, self.centres, strict=True)])
        near = self.tree.query_ball_point(centres, self.radii)
        hit = []
        for (i, lo, hi), T, idx in zip(self.bounds, poses, near, strict=True):
            if len(idx) <= COLLISION_POINTS:
                continue
            local = (self.points[np.sort(np.asarray(idx, np.int64))] - T[:3, 3]) @ T[:3, :3]
            inside = np.all((local >= lo - LINK_MARGIN) & (local <= hi + LINK_MARGIN), axis=1)
            if int(inside.sum()) > COLLISION_POINTS:
                hit.append(i)
        return hit


def _segment(q0: np.ndarray, q1: np.ndarray, step: float) -> np.ndarray:
    """(n,9) joint positions from q0 (exclusive) to q1 (inclusive), no joint changing by more than `step` rad
    between two."""
    n = max(1, int(np.ceil(float(np.max(np.abs(q1[:ARM_DOF] - q0[:ARM_DOF]))) / step)))
    return q0 + np.linspace(0.0, 1.0, n + 1)[1:, None] * (q1 - q0)


def _clear(arm: Franka, waypoints: list[np.ndarray], obstacles: Obstacles) -> bool:
    return all(not obstacles.colliding(arm, q)
               for a, b in zip(waypoints[:-1], waypoints[1:], strict=True) for q in _segment(a, b, CHECK_STEP))


def _raised(arm: Franka, q: np.ndarray) -> np.ndarray | None:
    """(9,) joint positions near q (9,) with the TCP `LIFT` higher, the same orientation (IK from q); None when
    out of reach."""
    up = arm.tcp_at(q)
    up[2, 3] += LIFT
    res = arm.ik(up, initial=q)
    if not res.ok or not arm.within_limits(res.qpos):
        return None
    out = np.asarray(res.qpos, np.float64)
    out[ARM_DOF:] = q[ARM_DOF:]
    return out


def _vias(arm: Franka, q0: np.ndarray, q1: np.ndarray) -> list[list[np.ndarray]]:
    """Candidate waypoint lists from q0 to q1 (9,) each, in order: straight; joint 1 turned first; over the hand
    raised `LIFT` above the straight path a third and two thirds of the way; down onto the ready pose from `LIFT`
    above it (after turning joint 1 first, or not); up from the start first, then over or down."""
    turned = q0.copy()
    turned[0] = q1[0]
    out = [[q0, q1], [q0, turned, q1]]
    for f in (1 / 3, 2 / 3):
        over = _raised(arm, q0 + f * (q1 - q0))
        if over is not None:
            out.append([q0, over, q1])
    above = _raised(arm, q1)
    if above is not None:
        out += [[q0, above, q1], [q0, turned, above, q1]]
    up = _raised(arm, q0)
    if up is not None:
        out.append([q0, up, q1])
        if above is not None:
            out.append([q0, up, above, q1])
    return out


def transit_path(arm: Franka, q0: np.ndarray, q1: np.ndarray, points: np.ndarray | None) -> np.ndarray | None:
    """(n,9) joint positions, one per control step at `JOINT_SPEED`, from q0 (exclusive) to q1 (inclusive): the
    first of the candidate paths (`_vias`) whose every pose clears the observed `points` (M,3) world metres (None:
    nothing observed, the straight path). When q1 itself collides (the ready pose is among the observed points) no
    path clears it: the straight path, logged. None when every path collides."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    step = JOINT_SPEED / CONTROL_HZ
    pts = np.zeros((0, 3)) if points is None else np.asarray(points, np.float64)
    pts = pts[np.linalg.norm(pts - pose_matrix(arm.robot.get_root_pose())[:3, 3], axis=1) < REACH]
    if not len(pts):
        return _segment(q0, q1, step)
    obstacles = Obstacles(pts, link_bounds(arm))
    if obstacles.colliding(arm, q1):
        log.info("the ready pose itself meets observed points: the straight transit, unchecked")
        return _segment(q0, q1, step)
    for way in _vias(arm, q0, q1):
        if _clear(arm, way, obstacles):
            return np.concatenate([_segment(a, b, step) for a, b in zip(way[:-1], way[1:], strict=True)])
    return None
