"""An episode's object before the arm (docs/conventions.md §11): its part boxes at a joint state, the start state
of its joints, the oracle's estimate of the target part, the door scale, and the point and direction the placement
puts within the arm's reach."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.annotate.view_labels import posed_boxes
from pipeline.assets.gapartnet_io import ObjectInfo
from pipeline.assets.recipes import joint_from_box
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.geometry.boxes import box_corners, box_pose
from pipeline.geometry.kinematics import link_poses
from pipeline.manipulation.episode_scene import start_position
from pipeline.manipulation.estimate_noise import EstimateNoise, noisy_estimate
from pipeline.manipulation.part_estimate import estimate
from pipeline.manipulation.placement import VERTICAL_COS, object_scale, off_axis, swing_scale
from pipeline.manipulation.roll_out import SLACK_DRAWS, SLACK_SHIFT, SLACK_TURN
from pipeline.manipulation.targets import HANDLE_CLASSES, Box, PartEstimate, attach_handle
from pipeline.manipulation.task_spec import plan, task_spec
from pipeline.render.views import link_vertices, posed_vertices
from pipeline.seeding import derive_seed

DOOR_CLASS = PART_BY_NAME["hinge_door"].id


def object_boxes(info: ObjectInfo, qpos: dict[str, float]) -> dict[str, tuple[int, Box]]:
    """part link -> (class id, Box) in the object frame (metres, unscaled) at joint positions `qpos`."""
    corners = posed_boxes(info, qpos)
    out = {}
    for p in info.parts:
        R, t, S = box_pose(corners[p.link])
        out[p.link] = (PART_BY_NAME[p.cls].id, Box(R, t, S))
    return out


def oracle_estimate(boxes: dict[str, tuple[int, Box]], link: str, task: str, T: np.ndarray,
                    scale: float, seen: dict[str, np.ndarray] | None = None) -> PartEstimate:
    """The ground-truth estimate: the annotated box of `link` and the handles, carried into the world; `seen`:
    link -> observed world points (N,3), which the boxes carry (`observed.refine`)."""
    seen = seen or {}
    world = {lk: (c, replace(b.transformed(T, scale), points=seen.get(lk))) for lk, (c, b) in boxes.items()}
    cls, box = world[link]
    return estimate(cls, box, [b for c, b in world.values() if c in HANDLE_CLASSES], task)


def slack_estimates(boxes: dict[str, tuple[int, Box]], link: str, task: str, T: np.ndarray, scale: float,
                    seed: int) -> list[PartEstimate]:
    """The oracle's estimate with its boxes moved by `roll_out.SLACK_SHIFT` metres and `SLACK_TURN` degrees, in
    `SLACK_DRAWS` draws seeded by the episode's `seed` alone (the same draws at every placement tried): what a
    placement with slack must also reach. Unrefined: there is no observation yet."""
    noise = EstimateNoise(SLACK_SHIFT, SLACK_TURN)
    return [noisy_estimate(boxes, link, task, T, scale, noise,
                           np.random.default_rng(derive_seed(seed, "placement-slack", str(k))))
            for k in range(SLACK_DRAWS)]


def part_swing_scale(boxes: dict[str, tuple[int, Box]], link: str, task: str) -> float:
    """`swing_scale` of the target part `link` (object frame, unscaled): its box corners about its hinge."""
    est = oracle_estimate(boxes, link, task, np.eye(4), 1.0)
    box = boxes[link][1]
    return swing_scale(task, box_corners(box.R, box.t, box.size), est.joint_axis, est.joint_origin)


def button_springs(info: ObjectInfo, boxes: dict[str, tuple[int, Box]]) -> tuple[str, ...]:
    """The joints (names) of the object's buttons: they get a return spring in an episode's scene."""
    button = PART_BY_NAME["slider_button"].id
    return tuple(info.joints[lk].name for lk, (c, _) in boxes.items() if c == button and lk in info.joints)


def episode_scale(points: np.ndarray, boxes: dict[str, tuple[int, Box]], link: str, task: str) -> float:
    """The object's scale in an episode: `object_scale` of its points (M,3) (object frame, unscaled) and at most
    the target part's `part_swing_scale`."""
    return min(object_scale(np.ptp(points, axis=0)), part_swing_scale(boxes, link, task))


def motion_sign(info: ObjectInfo, link: str, cls: int, box: Box) -> bool:
    """True when the joint's positive motion is the task's motion (the recipe axis of the annotated box)."""
    _, axis, _ = joint_from_box(cls, box.R, box.t, box.size)
    j_axis, _ = info.joint_world(link)
    return bool(axis is not None and float(j_axis @ axis) > 0)


OPEN_AT_START = frozenset({PART_BY_NAME["hinge_lid"].id})
"""classes that start at the open end of their range: lids (a laptop's screen, a printer's scanner) would cover
the buttons beneath them; no task targets them"""
AJAR = 0.2
"""radians a door without a handle starts open by: a parallel gripper cannot hold the free edge of a door closed
flush with its frame (a microwave's door beside its control panel), and the seed's heuristic pinches that edge"""


def start_qpos(info: ObjectInfo) -> dict[str, float]:
    """Every active joint at the closed end of its range (annotated parts by their recipe; others at the lower
    limit, or 0 where 0 is within an infinite range), except the classes in `OPEN_AT_START`, at the open end, and
    a door without a handle (`attach_handle`), open by `AJAR`."""
    rest = object_boxes(info, {})
    handles = [b for c, b in rest.values() if c in HANDLE_CLASSES]
    q = {}
    for child, j in info.joints.items():
        if j.type == "fixed":
            continue
        lo, hi = (j.limit if j.limit is not None else (-np.inf, np.inf))
        if child in rest and np.isfinite(lo) and np.isfinite(hi):
            cls, box = rest[child]
            along = motion_sign(info, child, cls, box)
            closed = start_position(lo, hi, along)
            if cls in OPEN_AT_START:
                q[j.name] = float(lo + hi - closed)
            elif cls == DOOR_CLASS and attach_handle(box, handles, task_spec("open_door").outward_axis) is None:
                q[j.name] = float(np.clip(closed + (AJAR if along else -AJAR), lo, hi))
            else:
                q[j.name] = closed
        else:
            q[j.name] = float(lo) if np.isfinite(lo) else 0.0
    return q


def anchor_point(boxes: dict[str, tuple[int, Box]], link: str, task: str, scale: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the placement puts the object, from the oracle's preferred plan at the identity pose (object frame,
    scaled): (3,) the point put on the task's reach point, the middle of the path the grasp point travels, so
    the whole motion stays in reach; (3,) the approach direction at the grasp; (3,) the direction turned towards
    the arm (`facing_arm`)."""
    est = oracle_estimate(boxes, link, task, np.eye(4), scale)
    p = plan(task, est)
    moving = np.concatenate([s.checked for s in p.segments if s.grasping or s.name == "press"])
    path = np.concatenate([p.grasp[None, :3, 3], moving[:, :3, 3]])
    return (path.min(0) + path.max(0)) / 2, p.grasp[:3, 2], facing_arm(task, est, p.grasp, moving)


def _level(d: np.ndarray) -> bool:
    n = float(np.linalg.norm(d))
    return n > 1e-6 and abs(float(d[2])) / n <= VERTICAL_COS


def facing_arm(task: str, est: PartEstimate, grasp: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """(3,) the object-frame direction that the placement turns towards the arm (world −x), from the estimate,
    the grasp pose (4,4) and the TCP poses (n,4,4) that move the part: the reverse of the hand's mean approach
    direction over the motion, so the hand points away from the base on average (a door's arc is centred on it);
    when that is near vertical, for a task with `TaskSpec.radial_facing` (a door's edge pinched from above) the
    mean direction from the hinge to the
    grasp point over the motion (the arc bulges towards the base: a hand pointing down reaches a ring around the
    base, 0.3-0.75 m out, and the arc's ends stay as near as its middle), else the part's outward axis
    (`TaskSpec.outward_axis`)."""
    m = moving[:, :3, 2].mean(0)
    if _level(m):
        return -m
    spec = task_spec(task)
    if spec.radial_facing:
        radial = off_axis(moving[:, :3, 3], est.joint_axis, est.joint_origin).mean(0)
        if _level(radial):
            return radial
    return est.box.R[:, spec.outward_axis]


def object_points(info: ObjectInfo, qpos: dict[str, float], boxes: dict[str, tuple[int, Box]]) -> np.ndarray:
    """(M,3) object-frame points (metres, unscaled) of the object at `qpos`: its visual mesh vertices, or its part
    boxes' corners when it has no readable mesh."""
    verts = link_vertices(info.visuals)
    if not verts:
        return np.concatenate([box_corners(b.R, b.t, b.size) for _, b in boxes.values()])
    return posed_vertices(verts, link_poses(info, qpos))
