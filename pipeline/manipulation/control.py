"""The control loop of an episode (docs/conventions.md §11): a plan followed step by step in physics, with the
checks that end it (a missed grasp, a slip, a blocked arm, a stall at the end of the part's travel, the step
budget, a physics blow-up), and the report camera that records key frames on the way."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol

import numpy as np

from pipeline.manipulation.compliance import REFIT_ANGLE, Feed, rest_of_arc
from pipeline.manipulation.episode_scene import EpisodeScene
from pipeline.manipulation.policies import Plan
from pipeline.manipulation.roll_out import IK_TOLERANCE, warm_start
from pipeline.manipulation.success import FLUNG
from pipeline.sim.franka import ARM_DOF, GRIPPER_CLOSED, Franka
from pipeline.sim.sapien_scene import pose_matrix

log = logging.getLogger(__name__)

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
"""control steps the final hold may be extended by while the part still moves (`hold_until_still`, by the
judge's own stillness test `SuccessRule.is_still`)"""
EMPTY_GRIP = 0.002
"""metres: fingers closer than this after closing hold nothing"""


class Grabber(Protocol):
    """Something the control loop calls every `record_every` control steps (a camera, a demonstration)."""

    def grab(self) -> None: ...


class Recorders:
    """Grabbers at their own rates (grabber, every so many control steps), the steps counted over the whole
    episode (its transit and every plan after it): the control loop calls `grab` every step (`record_every` 1)."""

    def __init__(self, *rates: tuple[Grabber, int]) -> None:
        self.rates, self.step = rates, 0

    def grab(self) -> None:
        self.step += 1
        for grabber, every in self.rates:
            if self.step % every == 0:
                grabber.grab()


class Recorder:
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


def drive_step(arm: Franka, q: np.ndarray, gripper: float, read_progress: Callable[[], float],
               progress: list[float]) -> bool:
    """One control step towards the joint positions `q` (9,) (arm joints used), the fingers at `gripper`, the
    target's progress appended; False when that progress is NaN or flung (`FLUNG`: the physics failing)."""
    arm.set_targets(np.concatenate([q[:ARM_DOF], [gripper, gripper]]))
    arm.set_gripper(gripper)
    arm.control_step()
    progress.append(float(read_progress()))
    return bool(FLUNG[0] <= progress[-1] <= FLUNG[1])  # NaN fails the test too


def follow_joints(arm: Franka, path: np.ndarray, gripper: float, read_progress: Callable[[], float],
                  progress: list[float], recorder: Grabber | None, record_every: int, max_steps: int) -> str:
    """Drive the arm along the joint positions `path` (n,9), one per control step (a transit,
    `transit.transit_path`), the fingers at `gripper`, appending the target's progress per step; returns the
    failure reason ('' when it ran to its end; 'too many steps' when `max_steps` steps ran out first, 'simulation
    error' on a NaN or flung progress)."""
    for step, q in enumerate(path, start=1):
        if step > max_steps:
            return "too many steps"
        if not drive_step(arm, q, gripper, read_progress, progress):
            return "simulation error"
        if recorder is not None and step % record_every == 0:
            recorder.grab()
    return ""


def _still(progress: list[float], tolerance: float = STILL_PROGRESS) -> bool:
    """True when the progress changed by less than `tolerance` over the last `STILL_STEPS` control steps."""
    return len(progress) > STILL_STEPS and abs(progress[-1] - progress[-1 - STILL_STEPS]) < tolerance


def hold_until_still(poses: np.ndarray, progress: list[float], still: Callable[[list[float]], bool]
                      ) -> Iterator[np.ndarray]:
    """The final hold's poses (n,4,4), then its last pose again while the part still moves (`still`, the judge's test,
    false), for at most `EXTRA_HOLD_STEPS` more steps: replanning from the observed part state, so a door that
    swings on after the hand stopped settles."""
    yield from poses
    for _ in range(EXTRA_HOLD_STEPS):
        if still(progress):
            return
        yield poses[-1]


def execute(scene: EpisodeScene, arm: Franka, p: Plan, read_progress: Callable[[], float], progress: list[float],
             link: str, recorder: Grabber | None, record_every: int, still: Callable[[list[float]], bool],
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
            steps = hold_until_still(poses, progress, still)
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
                        log.debug("step %d: IK cannot follow %s (error %.4f): holding", step, seg.name, res.error)
                        stalled, stalled_q = pose_matrix(arm.tcp_pose()), arm.qpos  # the arm's end of the motion:
                        break  # hold the part where it got to, as at a stall; the judge decides
                    return "ik failure"
                q = res.qpos
            step += 1
            if not drive_step(arm, q, seg.gripper, read_progress, progress):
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
                log.debug("step %d: %s stalls (lag %.3f m, held point %.3f m behind): holding", step, seg.name, lag,
                          drift)
                stalled, stalled_q = tcp, arm.qpos
                break
            if lag > TRACKING_LIMIT:
                return "arm blocked"
    return ""
