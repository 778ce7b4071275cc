"""One manipulation episode, end to end (docs/conventions.md §11): place the object, observe, estimate the target
part, plan, act in physics, judge.

`run_episode` never raises for anything that happens inside the episode: an object the arm cannot reach, a
perception miss, an IK failure, a slip, or an exception from SAPIEN / PhysX all become the episode's failure reason,
with the progress recorded up to that point. The judge (progress, slip and grasp checks) reads the simulation; the
policy sees only its `PartEstimate`.

The object's start state and the oracle's estimate are `pipeline.manipulation.start_state`; the placement search
and the kinematic roll-outs `pipeline.manipulation.roll_out`; the control loop (`_execute`) and the recording are
here.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.compliance import REFIT_ANGLE, Feed, rest_of_arc
from pipeline.manipulation.episode_scene import EpisodeScene, Observation, joint_of_link
from pipeline.manipulation.estimate_noise import EstimateNoise, noise_rng, noisy_estimate
from pipeline.manipulation.observed import link_points
from pipeline.manipulation.placement import object_scale, reach_point
from pipeline.manipulation.policies import Plan, plans
from pipeline.manipulation.roll_out import IK_TOLERANCE, best_plan, choose_placement, warm_start
from pipeline.manipulation.start_state import (
    anchor_point,
    motion_sign,
    object_boxes,
    object_points,
    oracle_estimate,
    part_swing_scale,
    start_qpos,
)
from pipeline.manipulation.success import FLUNG, JointRange, Outcome, SuccessRule, judge
from pipeline.manipulation.targets import TASK_CLASS, PartEstimate
from pipeline.sim.franka import ARM_DOF, GRIPPER_CLOSED, Franka
from pipeline.sim.sapien_scene import pose_matrix

log = logging.getLogger(__name__)
BUTTON_CLASS = PART_BY_NAME["slider_button"].id
DEFAULT_RULE = SuccessRule()

SLIP_DISTANCE = 0.06
"""metres between the TCP and the held point (moving with the part) at which the part has slipped"""
TRACKING_LIMIT = 0.08
"""metres between the TCP and its target at which the arm is blocked ('arm blocked': something stops the hand)"""
STALL_DISTANCE = 0.04
"""metres the TCP may lag its target while moving the part; beyond it the part has reached the end of its travel
(or is stuck), the motion stops and the arm holds where it is (replanning from the observed gripper state)"""
FOLLOW_DISTANCE = 0.01
"""metres the held point may fall behind the TCP while moving the part; beyond it, with the part still (its
progress changed less than `STILL_PROGRESS` over the last `STILL_STEPS` control steps), the part no longer follows
(the end of its travel: the fingers slide along it), the motion stops and the arm holds where it is"""
STILL_STEPS, STILL_PROGRESS = 5, 0.005
EXTRA_HOLD_STEPS = 100
"""control steps the final hold may be extended by while the part still moves (`_hold_until_still`, by the
judge's own stillness test `SuccessRule.is_still`)"""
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
    noise: EstimateNoise = EstimateNoise()
    """the oracle's estimate error (the tolerance curve; `estimate_noise`); ignored with an estimator"""
    placement: np.ndarray | None = None
    """(4,4) the object root's world pose to use instead of searching for one (the oracle's, recorded in its
    store: every method then runs in the oracle's scene without repeating the search)"""


@dataclass
class EpisodeResult:
    outcome: Outcome
    progress: np.ndarray
    """(T,) fraction of the motion range per control step"""
    estimate: PartEstimate | None = None
    frames: list[np.ndarray] = field(default_factory=list)
    """key frames (H,W,3) uint8 of the report camera, when recorded"""
    observation: Observation | None = None
    joint: JointRange = JointRange(1.0, False)
    """the target joint's range (what `judge` reads the trace with)"""
    placement: np.ndarray | None = None
    """(4,4) the object root's world pose the episode ran with (None: it failed before a placement)"""
    scale: float = float("nan")


def _progress_fn(scene: EpisodeScene, joint: str, along: bool) -> Callable[[], float]:
    lo, hi = scene.joint_limits(joint)
    start, span = (lo, hi - lo) if along else (hi, lo - hi)
    return lambda: (scene.qpos(joint) - start) / span


def run_episode(ep: Episode, estimator: Estimator | None = None, rule: SuccessRule = DEFAULT_RULE,
                record_every: int = 0, record_size: int = 256) -> EpisodeResult:
    """Run one episode. `estimator` None is the oracle (with `ep.noise`, a noisy one). `record_every` > 0 keeps a report-camera frame every so many
    control steps. Never raises for a failure inside the episode."""
    progress: list[float] = []
    scene: EpisodeScene | None = None
    est: PartEstimate | None = None
    obs: Observation | None = None
    frames: list[np.ndarray] = []
    jr = JointRange(1.0, False)
    placed: tuple[np.ndarray | None, float] = (None, float("nan"))
    try:
        info = read_object(Path(ep.folder))
        q0 = start_qpos(info)
        boxes = object_boxes(info, q0)
        if ep.link not in boxes:
            raise ValueError(f"link {ep.link!r} is not an annotated part")
        cls = boxes[ep.link][0]
        if cls != TASK_CLASS[ep.task]:
            raise ValueError(f"link {ep.link!r} is class {cls}, not the {ep.task} class {TASK_CLASS[ep.task]}")
        points = object_points(info, q0, boxes)
        scale = min(object_scale(np.ptp(points, axis=0)), part_swing_scale(boxes, ep.link, ep.task))
        anchor, approach, outward = anchor_point(boxes, ep.link, ep.task, scale)
        if ep.placement is not None:
            T = np.asarray(ep.placement, np.float64).reshape(4, 4)
        else:
            T = choose_placement(anchor, outward, points * scale, reach_point(ep.task, approach),
                                 lambda T: plans(ep.task, oracle_estimate(boxes, ep.link, ep.task, T, scale)))
        placed = (T, scale)
        springs = tuple(info.joints[lk].name for lk, (c, _) in boxes.items() if c == BUTTON_CLASS and lk in info.joints)
        scene = EpisodeScene(info, T, scale, q0, springs)
        joint = joint_of_link(scene, ep.link)
        along = motion_sign(info, ep.link, cls, boxes[ep.link][1])
        read_progress = _progress_fn(scene, joint.name, along)
        lo, hi = scene.joint_limits(joint.name)
        jr = JointRange(hi - lo, str(joint.type).startswith("revolute"))
        rng = np.random.default_rng(ep.seed)
        obs = scene.observe(rng, ep.image_size, ep.fov_deg)
        if estimator is None and ep.noise.exact:
            est = oracle_estimate(boxes, ep.link, ep.task, T, scale, link_points(obs, info.links))
        elif estimator is None:
            est = noisy_estimate(boxes, ep.link, ep.task, T, scale, ep.noise, noise_rng(ep.seed),
                                 link_points(obs, info.links))
        else:
            est = estimator(obs, ep)
        if est is None:
            return _finish(progress, rule, "perception miss", est, frames, obs, jr, placed)
        robot = scene.add_robot()
        recorder = _Recorder(scene, record_size) if record_every > 0 else None
        p, r = best_plan(robot, plans(ep.task, est))
        if r.ready is None:
            return _finish(progress, rule, "unreachable", est, frames, obs, jr, placed)
        ready = r.ready.copy()
        ready[ARM_DOF:] = p.segments[0].gripper
        robot.reset(ready)
        failure = _execute(scene, robot, p, read_progress, progress, ep.link, recorder, record_every,
                           lambda trace: rule.is_still(np.asarray(trace), jr), rule.max_steps, r.path)
        if recorder is not None:
            frames = recorder.frames
        return _finish(progress, rule, failure, est, frames, obs, jr, placed)
    except Exception as exc:  # noqa: BLE001 - any crash inside an episode is that episode's failure
        log.warning("episode %s %s %s: %s\n%s", Path(ep.folder).name, ep.link, ep.task, exc, traceback.format_exc())
        return _finish(progress, rule, "simulation error", est, frames, obs, jr, placed)
    finally:
        if scene is not None:
            scene.close()


def _finish(progress: list[float], rule: SuccessRule, failure: str, est: PartEstimate | None,
            frames: list[np.ndarray], obs: Observation | None, joint: JointRange,
            placed: tuple[np.ndarray | None, float]) -> EpisodeResult:
    trace = np.asarray(progress, np.float64)
    return EpisodeResult(judge(trace, joint, rule, failure), trace, est, frames, obs, joint, *placed)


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


def _still(progress: list[float], tolerance: float = STILL_PROGRESS) -> bool:
    """True when the progress changed by less than `tolerance` over the last `STILL_STEPS` control steps."""
    return len(progress) > STILL_STEPS and abs(progress[-1] - progress[-1 - STILL_STEPS]) < tolerance


def _hold_until_still(poses: np.ndarray, progress: list[float], still: Callable[[list[float]], bool]
                      ) -> Iterator[np.ndarray]:
    """The final hold's poses, then its last pose again while the part still moves (`still`, the judge's test,
    false), for at most `EXTRA_HOLD_STEPS` more steps: replanning from the observed part state, so a door that
    swings on after the hand stopped settles."""
    yield from poses
    for _ in range(EXTRA_HOLD_STEPS):
        if still(progress):
            return
        yield poses[-1]


def _execute(scene: EpisodeScene, arm: Franka, p: Plan, read_progress: Callable[[], float], progress: list[float],
             link: str, recorder: _Recorder | None, record_every: int, still: Callable[[list[float]], bool],
             max_steps: int, path: list[np.ndarray] | None = None) -> str:
    """Follow the plan step by step, appending the target's progress per control step; returns the failure reason
    ('' when the plan ran to its end; 'too many steps' when `max_steps` steps ran out before it did; 'simulation
    error' on a NaN or flung progress). `link`: the target part's link (slip checks); `still`: the judge's
    stillness test, which ends the final hold; `path`: the roll-out's joint path (`RollOut.path`), where each
    step's IK starts (`warm_start`; None: from the previous solution)."""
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
            steps = _hold_until_still(poses, progress, still)
        feed = Feed(steps)
        held_path: list[np.ndarray] = []
        replanned, left = False, len(seg.poses)
        for k, target in enumerate(feed):
            left -= 1
            if step >= max_steps:
                return "too many steps"
            if stalled_q is not None and seg.name == "hold":
                q = stalled_q  # hold the joints where they stopped (no IK: the pose is where the arm is)
            else:
                start = q if path is None or stalled is not None or replanned else warm_start(path, s, k, q)
                res = arm.ik(target, initial=start, free_axis=seg.free_axis)
                if (not res.ok and res.error > IK_TOLERANCE) or not arm.within_limits(res.qpos):
                    if seg.grasping and seg.name != "hold" and held_local is not None:
                        stalled, stalled_q = pose_matrix(arm.tcp_pose()), arm.qpos  # the arm's end of the motion:
                        break  # hold the part where it got to, as at a stall; the judge decides
                    return "ik failure"
                q = res.qpos
            arm.set_targets(np.concatenate([q[:ARM_DOF], [seg.gripper, seg.gripper]]))
            arm.set_gripper(seg.gripper)
            arm.control_step()
            step += 1
            progress.append(float(read_progress()))
            if not FLUNG[0] <= progress[-1] <= FLUNG[1]:  # NaN fails the test too
                return "simulation error"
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
            if seg.arc is not None and held_local is not None and not replanned:
                held_path.append(tcp[:3, 3])
                axis, total = seg.arc
                if len(held_path) >= 5 and total * len(held_path) / len(seg.poses) >= REFIT_ANGLE:
                    rest = rest_of_arc(tcp, np.asarray(held_path), axis, total, left)
                    replanned = True  # once: from here the hand follows the hinge its path showed
                    if rest is not None:
                        feed.swap(rest)
                        left = len(rest)
            lag = float(np.linalg.norm(tcp[:3, 3] - target[:3, 3]))
            if seg.grasping and seg.name != "hold" and (lag > STALL_DISTANCE or
                                                          (drift > FOLLOW_DISTANCE and _still(progress))):
                stalled, stalled_q = tcp, arm.qpos
                break
            if lag > TRACKING_LIMIT:
                return "arm blocked"
    return ""
