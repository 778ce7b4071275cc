"""One interaction trial in SAPIEN (docs/conventions.md §12): an object in an episode's scene, observed, one action on
a movable part's observed surface executed by the Franka controller, and its label (`trial_label`).

The scene is an episode's (`EpisodeScene`: the object placed where the oracle's episode placed it, every joint at
its closed end, the observation taken before the arm is added). The contact is drawn among the observed pixels of
links that an active joint moves (Where2act's movable-link mask, from the simulator's segmentation: trials are
training data); the action by `primitives.sample_action` (the first of `ACTION_DRAWS` draws whose contact the
arm can reach by IK along a collision-free transit, `draw_reachable`, `reach`), or given. The arm goes from its rest pose to the
action's ready pose along a collision-checked transit and follows the action's plan (`control.execute`); the
touched point is carried with its link to measure where it went.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.generate.builtin import surface_normals
from pipeline.geometry.camera import backproject
from pipeline.interaction.primitives import Action, action_plan, sample_action
from pipeline.interaction.trial_label import PRIMITIVES, WHERE2ACT, LabelRule, TrialOutcome, label_trial
from pipeline.manipulation.control import execute, follow_joints
from pipeline.manipulation.episode_scene import EpisodeScene, Observation, joint_of_link
from pipeline.manipulation.observed import scene_points
from pipeline.manipulation.policies import Plan
from pipeline.manipulation.roll_out import ROLL_OUT_STRIDE, RollOut, best_plan
from pipeline.manipulation.start_state import button_springs, object_boxes, start_qpos
from pipeline.manipulation.success import JointRange, SuccessRule
from pipeline.manipulation.transit import transit_path
from pipeline.sim.franka import ARM_DOF, Franka
from pipeline.sim.sapien_scene import pose_matrix

log = logging.getLogger(__name__)
TRIAL_STEPS = 600
"""control steps a trial may take (transit, approach and a primitive take under 300)"""
ACTION_DRAWS = 16
"""sampled actions a trial draws until the arm can reach one's contact (`reach`): Where2act's floating
gripper reaches every action; the Panda's base is fixed, and on `quick`'s train scenes half the single draws were
out of its reach (188 of 380 trials), training data that taught only where the arm cannot go"""


@dataclass(frozen=True)
class TrialSetup:
    """One trial: the object folder, its root's world pose (4,4) and scale (the oracle episode's placement), the
    trial's seed (viewpoint, contact and action), the primitive, the observation's size and field of view."""

    folder: str
    placement: np.ndarray
    scale: float
    seed: int
    primitive: str
    image_size: int = 128
    fov_deg: float = 35.0


@dataclass
class TrialRecord:
    """What one trial observed, did and measured: the object's observed points (M,3) and normals (M,3), world
    metres; the index of the contact among them, the link it lies on, which points lie on a link a joint moves
    (M,) bool (the movable-link mask), the action, the outcome and the label."""

    points: np.ndarray
    normals: np.ndarray
    contact: int
    link: str
    movable: np.ndarray
    action: Action
    outcome: TrialOutcome
    label: bool
    draws: int = 1
    """actions drawn until the arm reached one (`draw_reachable`; 1 for a given action)"""


def observed_pixels(obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observed pixels of the object: world points (M,3) metres, unit normals (M,3) facing the camera (from the
    depth image's neighbours, `generate.builtin.surface_normals`) and each one's link index (M,) into the object's
    link list (`Observation.link_seg`)."""
    cam = backproject(obs.depth, obs.K)
    keep = (obs.depth > 0) & (obs.link_seg >= 0)
    n_cam = surface_normals(cam, obs.depth > 0)
    R, t = obs.cam2world[:3, :3], obs.cam2world[:3, 3]
    return cam[keep] @ R.T + t, n_cam[keep] @ R.T, obs.link_seg[keep].astype(np.int64)


def run_trial(setup: TrialSetup, action: Action | None = None, rule: LabelRule = WHERE2ACT,
              n_points: int | None = None) -> TrialRecord | None:
    """Run one trial; None when the view shows no movable link. `action`: the action to take instead of a sampled
    one (its point need not be an observed one; the contact is then the nearest observed movable point).
    `n_points`: keep that many of the observed points (drawn by the trial's seed, the contact always kept; None:
    all). Never raises for what happens while the arm acts: an exception there is the trial's 'simulation
    error' (building the scene, the arm and the draws' kinematics may raise)."""
    info = read_object(Path(setup.folder))
    q0 = start_qpos(info)
    boxes = object_boxes(info, q0)
    springs = button_springs(info, boxes)
    scene = EpisodeScene(info, setup.placement, setup.scale, q0, springs, shadows=False)  # depth and links only
    try:
        rng = np.random.default_rng(setup.seed)
        obs = scene.observe(rng, setup.image_size, setup.fov_deg)
        movable_links = {j.child_link.name for j in scene.joints if j.child_link is not None}
        points, normals, which = observed_pixels(obs)
        movable = np.isin(which, [i for i, name in enumerate(info.links) if name in movable_links])
        if not movable.any():
            return None
        idx = np.flatnonzero(movable)
        robot, seen = scene.add_robot(), scene_points(obs)
        reached: Reach | None = None
        draws = 1
        if action is None:
            k, action, reached, draws = draw_reachable(points[idx], normals[idx], rng, setup.primitive,
                                                       lambda a: reach(robot, a, seen))
            contact = int(idx[k])
        else:
            contact = int(idx[np.argmin(np.linalg.norm(points[idx] - action.point, axis=1))])
        link = info.links[int(which[contact])]
        outcome, label = _act(scene, robot, link, action, rule, seen, reached)
        keep = np.arange(len(points))
        if n_points is not None:
            others = np.delete(keep, contact)
            keep = np.concatenate([[contact], rng.choice(others, min(n_points - 1, len(others)),
                                                         replace=len(others) < n_points - 1)])
            contact = 0
        return TrialRecord(points[keep], normals[keep], contact, link, movable[keep], action, outcome, label, draws)
    finally:
        scene.close()


R = TypeVar("R")


def draw_reachable(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator, primitive: str,
                   reaches: Callable[[Action], R | None], draws: int = ACTION_DRAWS) -> tuple[int, Action, R | None, int]:
    """Draw actions on points (N,3) with normals (N,3) (`primitives.sample_action`, from `rng`) until `reaches`
    gives something other than None for one, at most `draws` of them: (its point's index, the action, what
    `reaches` gave, the draws taken); the last draw and None when none reaches."""
    if draws < 1:
        raise ValueError(f"draws must be at least 1, got {draws}")
    for n in range(1, draws + 1):  # noqa: B007 - the count is returned
        k, action = sample_action(points, normals, rng, primitive)
        got = reaches(action)
        if got is not None:
            break
    return k, action, got, n


def contact_reached(p: Plan, r: RollOut) -> bool:
    """Whether the roll-out `r` of an action's plan `p` (`primitives.action_plan`) followed it as far as the contact:
    every checked pose of the segments before the primitive's own motion and that motion's first pose (one step
    past the contact: a push's approach is checked only every `ROLL_OUT_STRIDE` poses, short of the touch pose);
    the motion after it may stop short, as the stall at the end of a part's travel stops it."""
    if r.ready is None:
        return False
    for i, seg in enumerate(p.segments):
        got = len(r.path[i]) if i < len(r.path) else 0
        if seg.name in PRIMITIVES:
            return got >= 1
        if got < len(seg.checked[::ROLL_OUT_STRIDE]):
            return False
    return r.complete


@dataclass(frozen=True)
class Reach:
    """How the arm does an action from where it is: the action's plan, its kinematic roll-out (`best_plan`) and the
    collision-checked joint path (n,9) to the plan's ready pose (`transit_path`)."""

    plan: Plan
    roll_out: RollOut
    transit: np.ndarray


def reach(robot: Franka, action: Action, seen: np.ndarray | None) -> Reach | None:
    """How the arm reaches `action` (`Reach`), or None when it cannot: its roll-out stops before the contact
    (`contact_reached`) or every transit to the ready pose meets the observed points `seen` (M,3) world metres
    (None: nothing observed). Kinematics and collision checks only: nothing moves."""
    p, r = best_plan(robot, [action_plan(action)])
    if not contact_reached(p, r) or r.ready is None:
        return None
    ready = r.ready.copy()
    ready[ARM_DOF:] = p.segments[0].gripper
    way = transit_path(robot, robot.qpos, ready, seen)
    return None if way is None else Reach(p, r, way)


def perform(scene: EpisodeScene, robot: Franka, action: Action, link: str, read_progress: Callable[[], float],
            progress: list[float], still: Callable[[list[float]], bool], max_steps: int, seen: np.ndarray,
            reached: Reach | None = None) -> str:
    """Execute `action` on `link` with the arm, from wherever it is: the action's plan (`primitives.action_plan`),
    its roll-out, the collision-checked transit to its ready pose clear of the observed points `seen` (M,3) (or
    `reached`, that `reach` already found from here), then the plan (`control.execute`), the target's progress
    appended per control step, at most `max_steps` of them. Returns the failure reason ('' when it ran to its
    end); 'unreachable' (nothing moved) when `reach` finds no way."""
    got = reached if reached is not None else reach(robot, action, seen)
    if got is None:
        return "unreachable"
    p, gripper, start = got.plan, got.plan.segments[0].gripper, len(progress)
    failure = follow_joints(robot, got.transit, gripper, read_progress, progress, None, 0, max_steps)
    return failure or execute(scene, robot, p, read_progress, progress, link, None, 0, still,
                              max_steps - (len(progress) - start), got.roll_out.path)


def _act(scene: EpisodeScene, robot: Franka, link: str, action: Action, rule: LabelRule, seen: np.ndarray,
         reached: Reach | None) -> tuple[TrialOutcome, bool]:
    """Execute `action` on `link` in the scene with the arm `robot` (`reached`: how, when the draw found it),
    measure and label it."""
    joint = joint_of_link(scene, link)
    lo, hi = scene.joint_limits(joint.name)
    span = hi - lo
    q_start = scene.qpos(joint.name)
    link_entity = next(lk for lk in scene.object.links if lk.name == link)
    local = np.linalg.inv(pose_matrix(link_entity.entity_pose)) @ np.append(action.point, 1.0)
    progress: list[float] = []
    jr = JointRange(span, str(joint.type).startswith("revolute"))
    judge_rule = SuccessRule(max_steps=TRIAL_STEPS)

    def read_progress() -> float:
        return (scene.qpos(joint.name) - lo) / span

    def still(trace: list[float]) -> bool:
        return judge_rule.is_still(np.asarray(trace), jr)

    try:
        failure = perform(scene, robot, action, link, read_progress, progress, still, TRIAL_STEPS, seen, reached)
    except Exception as exc:  # noqa: BLE001 - a crash inside the simulation is the trial's failure
        log.warning("trial on %s: %s\n%s", link, exc, traceback.format_exc())
        failure = "simulation error"
    touch_end = (pose_matrix(link_entity.entity_pose) @ local)[:3]
    outcome = TrialOutcome(action.primitive, q_start, scene.qpos(joint.name), span, np.asarray(action.point),
                           touch_end, np.asarray(action.approach), failure)
    return outcome, label_trial(outcome, rule)
