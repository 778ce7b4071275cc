"""One manipulation episode, end to end (docs/conventions.md §11): place the object, observe, estimate the target
part, plan, act in physics, judge.

`run_episode` never raises for anything that happens inside the episode: an object the arm cannot reach, a
perception miss, an IK failure, a slip, or an exception from SAPIEN / PhysX all become the episode's failure reason,
with the progress recorded up to that point. The judge (progress, slip and grasp checks) reads the simulation; the
policy sees only its `PartEstimate`.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.annotate.view_labels import posed_boxes
from pipeline.assets.gapartnet_io import ObjectInfo, read_object
from pipeline.assets.recipes import joint_from_box
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.geometry.boxes import box_corners, box_pose
from pipeline.geometry.kinematics import link_poses
from pipeline.manipulation.episode_scene import EpisodeScene, Observation, joint_of_link, start_position
from pipeline.manipulation.placement import (
    VERTICAL_COS,
    keep_clear,
    object_scale,
    off_axis,
    placement,
    reach_point,
    swing_scale,
)
from pipeline.manipulation.policies import Plan, plan, plans
from pipeline.manipulation.success import Outcome, SuccessRule, judge
from pipeline.manipulation.targets import (
    HANDLE_CLASSES,
    TASK_CLASS,
    Box,
    PartEstimate,
    attach_handle,
    estimate,
    outward_axis,
)
from pipeline.render.views import link_vertices, posed_vertices
from pipeline.sim.franka import ARM_DOF, GRIPPER_CLOSED, SIM_HZ, Franka
from pipeline.sim.sapien_scene import new_scene, pose_matrix

log = logging.getLogger(__name__)
BUTTON_CLASS = PART_BY_NAME["slider_button"].id
DOOR_CLASS = PART_BY_NAME["hinge_door"].id
DEFAULT_RULE = SuccessRule()

IK_TOLERANCE = 0.01
"""metres (and radians, combined norm) of remaining pose error above which an IK solution is a failure"""
SLIP_DISTANCE = 0.06
"""metres between the TCP and the held point (moving with the part) at which the part has slipped"""
TRACKING_LIMIT = 0.08
"""metres between the TCP and its target at which the arm is blocked (a collision)"""
STALL_DISTANCE = 0.04
"""metres the TCP may lag its target while moving the part; beyond it the part has reached the end of its travel
(or is stuck), the motion stops and the arm holds where it is (replanning from the observed gripper state)"""
FOLLOW_DISTANCE = 0.01
"""metres the held point may fall behind the TCP while moving the part; beyond it, with the part still (its
progress changed less than `STILL_PROGRESS` over the last `STILL_STEPS` control steps), the part no longer follows
(the end of its travel: the fingers slide along it), the motion stops and the arm holds where it is"""
STILL_STEPS, STILL_PROGRESS = 5, 0.005
EXTRA_HOLD_STEPS = 100
"""control steps the final hold may be extended by while the part still moves (`_hold_until_still`)"""
PLACEMENT_OFFSETS = ((0.0, 0.0, 0.0), (-0.1, 0.0, 0.0), (0.0, 0.15, 0.0), (0.0, -0.15, 0.0), (0.1, 0.0, 0.0),
                     (-0.1, 0.15, 0.0), (-0.1, -0.15, 0.0), (0.0, 0.0, -0.1), (0.0, 0.0, 0.1), (-0.2, 0.0, 0.0),
                     (0.0, 0.0, -0.2), (-0.1, 0.0, -0.2), (0.0, 0.0, -0.3), (0.0, 0.3, 0.0), (0.0, -0.3, 0.0))
"""metres added to the task's reach point, in order, until a roll-out of the oracle's plans is good
(`choose_placement`)"""
GOOD_MARGIN = 0.15
"""radians from the joint limits that a roll-out keeps all along for the search to stop at it (`roll_out`)"""
ROLL_OUT_STRIDE = 5
"""control steps between the plan's poses that a roll-out follows (`roll_out`)"""
EMPTY_GRIP = 0.002
"""metres: fingers closer than this after closing hold nothing"""

Estimator = Callable[[Observation, "Episode"], PartEstimate | None]
"""observation, episode -> the target part's estimate (world), or None (a perception miss)"""


@dataclass
class Episode:
    """One candidate: the object folder, its target part's link, the task."""

    folder: str
    link: str
    task: str
    seed: int
    image_size: int = 128
    fov_deg: float = 35.0


@dataclass
class EpisodeResult:
    outcome: Outcome
    progress: np.ndarray
    """(T,) fraction of the motion range per control step"""
    estimate: PartEstimate | None = None
    frames: list[np.ndarray] = field(default_factory=list)
    """key frames (H,W,3) uint8 of the report camera, when recorded"""
    observation: Observation | None = None


def object_boxes(info: ObjectInfo, qpos: dict[str, float]) -> dict[str, tuple[int, Box]]:
    """part link -> (class id, Box) in the object frame (metres, unscaled) at joint positions `qpos`."""
    corners = posed_boxes(info, qpos)
    out = {}
    for p in info.parts:
        R, t, S = box_pose(corners[p.link])
        out[p.link] = (PART_BY_NAME[p.cls].id, Box(R, t, S))
    return out


def oracle_estimate(boxes: dict[str, tuple[int, Box]], link: str, task: str, T: np.ndarray,
                    scale: float) -> PartEstimate:
    """The ground-truth estimate: the annotated box of `link` and the handles, carried into the world."""
    cls, box = boxes[link]
    handles = [b.transformed(T, scale) for c, b in boxes.values() if c in HANDLE_CLASSES]
    return estimate(cls, box.transformed(T, scale), handles, task)


def part_swing_scale(boxes: dict[str, tuple[int, Box]], link: str, task: str) -> float:
    """`swing_scale` of the target part `link` (object frame, unscaled): its box corners about its hinge."""
    est = oracle_estimate(boxes, link, task, np.eye(4), 1.0)
    box = boxes[link][1]
    return swing_scale(task, box_corners(box.R, box.t, box.size), est.joint_axis, est.joint_origin)


def _motion_sign(info: ObjectInfo, link: str, cls: int, box: Box) -> bool:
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
            along = _motion_sign(info, child, cls, box)
            closed = start_position(lo, hi, along)
            if cls in OPEN_AT_START:
                q[j.name] = float(lo + hi - closed)
            elif cls == DOOR_CLASS and attach_handle(box, handles, "open_door") is None:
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
    moving = np.concatenate([s.poses for s in p.segments if s.grasping or s.name == "press"])
    path = np.concatenate([p.grasp[None, :3, 3], moving[:, :3, 3]])
    return (path.min(0) + path.max(0)) / 2, p.grasp[:3, 2], facing_arm(task, est, p.grasp, moving)


def _level(d: np.ndarray) -> bool:
    n = float(np.linalg.norm(d))
    return n > 1e-6 and abs(float(d[2])) / n <= VERTICAL_COS


def facing_arm(task: str, est: PartEstimate, grasp: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """(3,) the object-frame direction that the placement turns towards the arm (world −x), from the estimate,
    the grasp pose (4,4) and the TCP poses (n,4,4) that move the part: the reverse of the hand's mean approach
    direction over the motion, so the hand points away from the base on average (a door's arc is centred on it);
    when that is near vertical, for a door (its edge pinched from above) the mean direction from the hinge to the
    grasp point over the motion (the arc bulges towards the base: a hand pointing down reaches a ring around the
    base, 0.3-0.75 m out, and the arc's ends stay as near as its middle), else the part's outward axis
    (`outward_axis`)."""
    m = moving[:, :3, 2].mean(0)
    if _level(m):
        return -m
    if task == "open_door":
        radial = off_axis(moving[:, :3, 3], est.joint_axis, est.joint_origin).mean(0)
        if _level(radial):
            return radial
    return est.box.R[:, outward_axis(task)]


def _progress_fn(scene: EpisodeScene, joint: str, along: bool) -> Callable[[], float]:
    lo, hi = scene.joint_limits(joint)
    start, span = (lo, hi - lo) if along else (hi, lo - hi)
    return lambda: (scene.qpos(joint) - start) / span


def run_episode(ep: Episode, estimator: Estimator | None = None, rule: SuccessRule = DEFAULT_RULE,
                record_every: int = 0, record_size: int = 256) -> EpisodeResult:
    """Run one episode. `estimator` None is the oracle. `record_every` > 0 keeps a report-camera frame every so many
    control steps. Never raises for a failure inside the episode."""
    progress: list[float] = []
    scene: EpisodeScene | None = None
    est: PartEstimate | None = None
    obs: Observation | None = None
    frames: list[np.ndarray] = []
    try:
        info = read_object(Path(ep.folder))
        q0 = start_qpos(info)
        boxes = object_boxes(info, q0)
        if ep.link not in boxes:
            raise ValueError(f"link {ep.link!r} is not an annotated part")
        cls = boxes[ep.link][0]
        if cls != TASK_CLASS[ep.task]:
            raise ValueError(f"link {ep.link!r} is class {cls}, not the {ep.task} class {TASK_CLASS[ep.task]}")
        points = _object_points(info, q0, boxes)
        scale = min(object_scale(np.ptp(points, axis=0)), part_swing_scale(boxes, ep.link, ep.task))
        anchor, approach, outward = anchor_point(boxes, ep.link, ep.task, scale)
        T = choose_placement(anchor, outward, points * scale, reach_point(ep.task, approach),
                             lambda T: plans(ep.task, oracle_estimate(boxes, ep.link, ep.task, T, scale)))
        springs = tuple(info.joints[lk].name for lk, (c, _) in boxes.items() if c == BUTTON_CLASS and lk in info.joints)
        scene = EpisodeScene(info, T, scale, q0, springs)
        joint = joint_of_link(scene, ep.link)
        along = _motion_sign(info, ep.link, cls, boxes[ep.link][1])
        read_progress = _progress_fn(scene, joint.name, along)
        rng = np.random.default_rng(ep.seed)
        obs = scene.observe(rng, ep.image_size, ep.fov_deg)
        if estimator is None:
            est = oracle_estimate(boxes, ep.link, ep.task, T, scale)
        else:
            est = estimator(obs, ep)
        if est is None:
            return _finish(progress, rule, "perception miss", est, frames, obs)
        robot = scene.add_robot()
        recorder = _Recorder(scene, record_size) if record_every > 0 else None
        p, r = best_plan(robot, plans(ep.task, est))
        if r.ready is None:
            return _finish(progress, rule, "unreachable", est, frames, obs)
        ready = r.ready.copy()
        ready[ARM_DOF:] = p.segments[0].gripper
        robot.reset(ready)
        failure = _execute(scene, robot, p, read_progress, progress, ep.link, recorder, record_every, rule.max_steps,
                           r.path)
        if recorder is not None:
            frames = recorder.frames
        return _finish(progress, rule, failure, est, frames, obs)
    except Exception as exc:  # noqa: BLE001 - any crash inside an episode is that episode's failure
        log.warning("episode %s %s %s: %s\n%s", Path(ep.folder).name, ep.link, ep.task, exc, traceback.format_exc())
        return _finish(progress, rule, "simulation error", est, frames, obs)
    finally:
        if scene is not None:
            scene.close()


def _object_points(info: ObjectInfo, qpos: dict[str, float], boxes: dict[str, tuple[int, Box]]) -> np.ndarray:
    """(M,3) object-frame points (metres, unscaled) of the object at `qpos`: its visual mesh vertices, or its part
    boxes' corners when it has no readable mesh."""
    verts = link_vertices(info.visuals)
    if not verts:
        return np.concatenate([box_corners(b.R, b.t, b.size) for _, b in boxes.values()])
    return posed_vertices(verts, link_poses(info, qpos))


def _finish(progress: list[float], rule: SuccessRule, failure: str, est: PartEstimate | None,
            frames: list[np.ndarray], obs: Observation | None) -> EpisodeResult:
    trace = np.asarray(progress, np.float64)
    return EpisodeResult(judge(trace, rule, failure), trace, est, frames, obs)


class _Recorder:
    """A fixed report camera beside the arm, looking at the reach area."""

    def __init__(self, scene: EpisodeScene, size: int) -> None:
        from pipeline.geometry.camera import look_at

        self.scene = scene
        self.frames: list[np.ndarray] = []
        self.cam = scene.scene.add_camera("report", size, size, float(np.radians(50.0)), 0.01, 100.0)
        self.T = look_at(np.array([0.35, -1.7, 1.2]), np.array([0.5, 0.0, 0.45]))
        self.grab()  # the first picture of a new camera in a worker process can come back empty: discard it
        self.frames.clear()

    def grab(self) -> None:
        from pipeline.render.views import capture

        cap = capture(self.cam, self.T, {})
        self.frames.append(cap.rgb.copy())


@dataclass
class RollOut:
    """A kinematic roll-out of a plan: `ready` (9,) the joint positions the arm is reset to (None: the ready pose
    is out of reach); `complete`: IK followed every segment; `margin`: radians, the smallest distance of an arm
    joint from its limits along the way (how far from the edge of the arm's reach the plan runs); `path`: per
    segment, (m,9) the joint positions at its poses 0, `ROLL_OUT_STRIDE`, 2·`ROLL_OUT_STRIDE`, … as far as the
    roll-out got (`warm_start`)."""

    ready: np.ndarray | None
    complete: bool
    margin: float
    """for an incomplete roll-out: minus the number of poses it did not reach"""
    path: list[np.ndarray] = field(default_factory=list)

    @property
    def good(self) -> bool:
        """complete, and `GOOD_MARGIN` from the limits all along: the searches stop at it"""
        return self.complete and self.margin >= GOOD_MARGIN

    def better_than(self, other: RollOut | None) -> bool:
        return other is None or (self.complete, self.margin) > (other.complete, other.margin)


def warm_start(path: list[np.ndarray], segment: int, k: int, previous: np.ndarray) -> np.ndarray:
    """(9,) where IK starts for pose `k` of plan segment `segment`: the roll-out's joint positions there
    (`RollOut.path`, interpolated between its poses), so that the arm follows the branch of the arm's redundancy
    the roll-out checked (solved from the previous solution at every 20 ms step, the IK drifts along the arm's
    self-motion, e.g. straightening the elbow to its limit where the roll-out bent it); `previous` (9,) beyond
    the roll-out's path."""
    qs = path[segment] if segment < len(path) else np.empty((0, len(previous)))
    j, f = divmod(k, ROLL_OUT_STRIDE)
    if j >= len(qs):
        return previous
    q = qs[j] if j + 1 >= len(qs) else qs[j] + (f / ROLL_OUT_STRIDE) * (qs[j + 1] - qs[j])
    out = np.array(previous, np.float64)
    out[:ARM_DOF] = q[:ARM_DOF]
    return out


def roll_out(arm: Franka, p: Plan) -> RollOut:
    """Follow the plan by IK alone (every `ROLL_OUT_STRIDE` poses, no physics) from each of `Franka.ik_goals` for
    its ready pose, nearest the arm's current positions first: the first complete one with `GOOD_MARGIN`, else the
    complete one with the largest margin, else the one that follows the most poses (joints 5 and 6 at their limits
    midway end a door's arc)."""
    todo = [(i, T, seg.free_axis) for i, seg in enumerate(p.segments) for T in seg.poses[::ROLL_OUT_STRIDE]]
    best: RollOut | None = None
    for g in arm.ik_goals(p.ready, IK_TOLERANCE):
        q, n = g.qpos, 0
        margin = arm.limit_margin(q)
        path: list[list[np.ndarray]] = [[] for _ in p.segments]
        for i, T, free in todo:
            res = arm.ik(T, initial=q, free_axis=free)
            if res.error > IK_TOLERANCE:
                break
            q, n = res.qpos, n + 1
            path[i].append(q)
            margin = min(margin, arm.limit_margin(q))
        r = RollOut(g.qpos, n == len(todo), margin if n == len(todo) else -float(len(todo) - n),
                    [np.asarray(qs).reshape(-1, len(g.qpos)) for qs in path])
        if r.good:
            return r
        if r.better_than(best):
            best = r
    return best if best is not None else RollOut(None, False, -np.inf)


_KINEMATIC: list[Franka] = []


def kinematic_arm() -> Franka:
    """A Panda at the origin of a scene of its own, for kinematics only (placement checks; never stepped), one
    per process."""
    if not _KINEMATIC:
        _KINEMATIC.append(Franka(new_scene(1.0 / SIM_HZ, lights=False)))
    return _KINEMATIC[0]


def best_plan(arm: Franka, candidates: list[Plan]) -> tuple[Plan, RollOut]:
    """Of the plans, the first whose roll-out is complete with `GOOD_MARGIN`, else the one with the best
    roll-out (`RollOut.better_than`; the earlier on ties)."""
    best: tuple[Plan, RollOut] | None = None
    for p in candidates:
        r = roll_out(arm, p)
        if r.good:
            return p, r
        if best is None or r.better_than(best[1]):
            best = (p, r)
    assert best is not None
    return best


def choose_placement(anchor: np.ndarray, outward: np.ndarray, points: np.ndarray, reach: np.ndarray,
                     plans_at: Callable[[np.ndarray], list[Plan]]) -> np.ndarray:
    """(4,4) the object's world pose: `placement` of the object-frame `anchor` (3,) at the reach point `reach`
    (3,) moved by each of `PLACEMENT_OFFSETS` in turn and kept clear of the base (`keep_clear`, `points` (M,3)
    object frame, scaled): the first whose plans (`plans_at(T)`, `best_plan`) the arm follows kinematically with
    `GOOD_MARGIN`, else the one with the best roll-out (the unmoved one when none is complete)."""
    arm = kinematic_arm()
    centre = (points.min(0) + points.max(0)) / 2
    best: tuple[np.ndarray, RollOut] | None = None
    for off in PLACEMENT_OFFSETS:
        T = keep_clear(placement(anchor, outward, 1.0, reach + np.asarray(off), centre), points)
        _, r = best_plan(arm, plans_at(T))
        if r.good:
            return T
        if best is None or (r.complete and r.better_than(best[1])):
            best = (T, r)
    assert best is not None
    return best[0]


def _still(progress: list[float], tolerance: float = STILL_PROGRESS) -> bool:
    """True when the progress changed by less than `tolerance` over the last `STILL_STEPS` control steps."""
    return len(progress) > STILL_STEPS and abs(progress[-1] - progress[-1 - STILL_STEPS]) < tolerance


def _hold_until_still(poses: np.ndarray, progress: list[float]) -> Iterator[np.ndarray]:
    """The final hold's poses, then its last pose again while the part still moves (its progress changed by
    `STILL_PROGRESS` or more over the last `STILL_STEPS` steps), for at most `EXTRA_HOLD_STEPS` more steps:
    replanning from the observed part state, so a door that swings on after the hand stopped settles."""
    yield from poses
    for _ in range(EXTRA_HOLD_STEPS):
        if _still(progress, STILL_PROGRESS / 2):
            return
        yield poses[-1]


def _execute(scene: EpisodeScene, arm: Franka, p: Plan, read_progress: Callable[[], float], progress: list[float],
             link: str, recorder: _Recorder | None, record_every: int, max_steps: int,
             path: list[np.ndarray] | None = None) -> str:
    """Follow the plan step by step, appending the target's progress per control step; returns the failure reason
    ('' when the plan ran to its end). `link`: the target part's link (slip checks); `path`: the roll-out's
    joint path (`RollOut.path`), where each step's IK starts (`warm_start`; None: from the previous solution)."""
    q = arm.qpos
    held_local: np.ndarray | None = None
    link_entity = next(lk for lk in scene.object.links if lk.name == link)
    step = 0
    stalled: np.ndarray | None = None
    stalled_q: np.ndarray | None = None
    for s, seg in enumerate(p.segments):
        if not seg.grasping:  # released (a second grasp follows): a stall before it no longer holds the arm
            stalled = stalled_q = None
        poses = seg.poses if stalled is None or seg.name != "hold" else np.repeat(stalled[None], len(seg.poses), 0)
        steps: Iterable[np.ndarray] = poses
        if seg is p.segments[-1] and seg.name == "hold":
            steps = _hold_until_still(poses, progress)
        for k, target in enumerate(steps):
            if step >= max_steps:
                return ""
            if stalled_q is not None and seg.name == "hold":
                q = stalled_q  # hold the joints where they stopped (no IK: the pose is where the arm is)
            else:
                start = q if path is None or stalled is not None else warm_start(path, s, k, q)
                res = arm.ik(target, initial=start, free_axis=seg.free_axis)
                if (not res.ok and res.error > IK_TOLERANCE) or not arm.within_limits(res.qpos):
                    return "ik failure"
                q = res.qpos
            arm.set_targets(np.concatenate([q[:ARM_DOF], [seg.gripper, seg.gripper]]))
            arm.set_gripper(seg.gripper)
            arm.control_step()
            step += 1
            progress.append(float(read_progress()))
            if recorder is not None and step % record_every == 0:
                recorder.grab()
            tcp = pose_matrix(arm.tcp_pose())
            if seg.name == "close" and k == len(seg.poses) - 1:
                fingers = arm.qpos[ARM_DOF:]
                if float(fingers.max()) < GRIPPER_CLOSED + EMPTY_GRIP:
                    return "no grasp"
                held_local = np.linalg.inv(pose_matrix(link_entity.entity_pose)) @ tcp
            drift = 0.0
            if seg.grasping and held_local is not None:
                held = pose_matrix(link_entity.entity_pose) @ held_local
                drift = float(np.linalg.norm(held[:3, 3] - tcp[:3, 3]))
                if drift > SLIP_DISTANCE:
                    return "slipped"
            lag = float(np.linalg.norm(tcp[:3, 3] - target[:3, 3]))
            if seg.grasping and seg.name != "hold" and (lag > STALL_DISTANCE or
                                                          (drift > FOLLOW_DISTANCE and _still(progress))):
                stalled, stalled_q = tcp, arm.qpos
                break
            if lag > TRACKING_LIMIT:
                return "collision"
    return ""
