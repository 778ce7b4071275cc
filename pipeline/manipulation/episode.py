"""One manipulation episode, end to end (docs/conventions.md §11): place the object, observe, estimate the target
part, plan, act in physics, judge.

`run_episode` never raises for anything that happens inside the episode: an object the arm cannot reach, a
perception miss, an IK failure, a slip, or an exception from SAPIEN / PhysX all become the episode's failure reason,
with the progress recorded up to that point. The judge (progress, slip and grasp checks) reads the simulation; the
policy sees only its `PartEstimate`.

The object's start state and the oracle's estimate are `pipeline.manipulation.start_state`; the placement search
and the kinematic roll-outs `pipeline.manipulation.roll_out`; the control loop and the recording
`pipeline.manipulation.control`; another grasp after a missed one `pipeline.manipulation.grasp_retry`. `Seams`
names the steps an episode calls, so a test can watch or replace one without patching a module.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.imitation.demonstration import DEMO_EVERY, DemoRecorder, DemoRequest
from pipeline.manipulation.control import Grabber, Recorder, Recorders, execute, follow_joints
from pipeline.manipulation.episode_scene import EpisodeScene, Observation, joint_of_link
from pipeline.manipulation.estimate_noise import EstimateNoise, noise_rng, noisy_estimate
from pipeline.manipulation.grasp_retry import GRASP_RETRIES, retry_plan
from pipeline.manipulation.observed import link_points, scene_points
from pipeline.manipulation.placement import reach_point
from pipeline.manipulation.policies import Plan
from pipeline.manipulation.roll_out import RollOut, best_plan, choose_placement, kinematic_arm
from pipeline.manipulation.start_state import (
    anchor_point,
    button_springs,
    episode_scale,
    motion_sign,
    object_boxes,
    object_points,
    oracle_estimate,
    slack_estimates,
    start_qpos,
)
from pipeline.manipulation.success import JointRange, Outcome, SuccessRule, judge
from pipeline.manipulation.targets import PartEstimate, PerceptionMiss
from pipeline.manipulation.task_spec import plans, task_spec
from pipeline.manipulation.transit import transit_path
from pipeline.sim.franka import ARM_DOF
from pipeline.sim.sapien_scene import pose_matrix

log = logging.getLogger(__name__)
DEFAULT_RULE = SuccessRule()

@dataclass(frozen=True)
class Seams:
    """The steps `run_episode` calls, the real ones by default; a test passes its own (a spy around the real one)
    to see how an episode was reached. `search`: `roll_out.choose_placement`; `choose_plan`: `roll_out.best_plan`;
    `execute`: `control.execute`; `scene`: the `EpisodeScene` class (or a factory with its signature);
    `grasp_retries`: the offsets of the tries after a missed grasp (`grasp_retry.GRASP_RETRIES`); `transit`: the
    arm's joint path from its rest pose to the plan's ready pose (`transit.transit_path`)."""

    search: Callable[..., np.ndarray] = choose_placement
    choose_plan: Callable[..., tuple[Plan, RollOut]] = best_plan
    execute: Callable[..., str] = execute
    scene: Callable[..., EpisodeScene] = EpisodeScene
    grasp_retries: tuple[tuple[float, float, float], ...] = GRASP_RETRIES
    transit: Callable[..., np.ndarray | None] = transit_path


REAL = Seams()

Estimator = Callable[[Observation, "Episode"], PartEstimate | PerceptionMiss | None]
"""observation, episode -> the target part's estimate (world), or a perception miss (`PerceptionMiss` saying why,
or None)"""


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
    detail: str = ""
    """a perception miss: why (`PerceptionMiss.reason`); '' otherwise"""
    estimate_offset: float = float("nan")
    """metres between the estimated and the true target part's box centre (world); NaN without an estimate"""


def progress_reader(scene: EpisodeScene, joint: str, along: bool) -> Callable[[], float]:
    """The target's progress now: the fraction of `joint`'s range covered from its closed end (`along`: the
    task's motion is the joint's positive one)."""
    lo, hi = scene.joint_limits(joint)
    start, span = (lo, hi - lo) if along else (hi, lo - hi)
    return lambda: (scene.qpos(joint) - start) / span


def run_episode(ep: Episode, estimator: Estimator | None = None, rule: SuccessRule = DEFAULT_RULE,
                record_every: int = 0, record_size: int = 256, seams: Seams = REAL,
                demo: DemoRequest | None = None) -> EpisodeResult:
    """Run one episode. `estimator` None is the oracle (with `ep.noise`, a noisy one). `record_every` > 0 keeps a
    report-camera frame every so many control steps (counted over the episode). `demo`: record the episode as a
    demonstration (its recorder is left in `demo.recorder`). A missed grasp is tried again with the plan moved by
    each of `seams.grasp_retries` in turn. The scene's lights cast shadows only for an `estimator` (a network reads
    the observation's colours) or the report's frames (`episode_scene`). Never raises for a failure inside the
    episode."""
    progress: list[float] = []
    scene: EpisodeScene | None = None
    est: PartEstimate | None = None
    obs: Observation | None = None
    frames: list[np.ndarray] = []
    jr = JointRange(1.0, False)
    placed: tuple[np.ndarray | None, float] = (None, float("nan"))
    truth: np.ndarray | None = None  # (3,) the target part's true box centre in the world
    try:
        info = read_object(Path(ep.folder))
        q0 = start_qpos(info)
        boxes = object_boxes(info, q0)
        if ep.link not in boxes:
            raise ValueError(f"link {ep.link!r} is not an annotated part")
        cls = boxes[ep.link][0]
        spec = task_spec(ep.task)
        if cls != spec.part_class:
            raise ValueError(f"link {ep.link!r} is class {cls}, not the {ep.task} class {spec.part_class}")
        points = object_points(info, q0, boxes)
        scale = episode_scale(points, boxes, ep.link, ep.task)
        anchor, approach, outward = anchor_point(boxes, ep.link, ep.task, scale)
        if ep.placement is not None:
            T = np.asarray(ep.placement, np.float64).reshape(4, 4)
        else:
            T = seams.search(anchor, outward, points * scale, reach_point(ep.task, approach),
                             lambda T: plans(ep.task, oracle_estimate(boxes, ep.link, ep.task, T, scale)),
                             kinematic_arm(),
                             lambda T: [plans(ep.task, e) for e in slack_estimates(boxes, ep.link, ep.task, T,
                                                                                    scale, ep.seed)])
        placed = (T, scale)
        truth = boxes[ep.link][1].transformed(T, scale).t
        springs = button_springs(info, boxes)
        scene = seams.scene(info, T, scale, q0, springs, shadows=estimator is not None or record_every > 0)
        joint = joint_of_link(scene, ep.link)
        along = motion_sign(info, ep.link, cls, boxes[ep.link][1])
        read_progress = progress_reader(scene, joint.name, along)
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
            got = estimator(obs, ep)
            if not isinstance(got, PartEstimate):
                why = got.reason if isinstance(got, PerceptionMiss) else ""
                log.info("perception miss %s %s %s: %s", Path(ep.folder).name, ep.link, ep.task, why or "no estimate")
                return replace(_finish(progress, rule, "perception miss", None, frames, obs, jr, placed), detail=why)
            est = got
        est = replace(est, scene=scene_points(obs))  # every method plans around what the camera saw
        robot = scene.add_robot()
        rates: list[tuple[Grabber, int]] = []
        if record_every > 0:
            camera = Recorder(scene, record_size)
            frames = camera.frames  # the recorder appends to it: every return below keeps the frames so far
            rates.append((camera, record_every))
        if demo is not None:
            demo.recorder = DemoRecorder(scene, robot, demo.n_points, ep.seed, ep.fov_deg)
            rates.append((demo.recorder, DEMO_EVERY))
        recorder = Recorders(*rates) if rates else None
        record_every = 1 if rates else 0  # the recorders count the episode's steps themselves

        def still(trace: list[float]) -> bool:
            return rule.is_still(np.asarray(trace), jr)

        p, r = seams.choose_plan(robot, plans(ep.task, est))
        if r.ready is None:
            return _finish(progress, rule, "unreachable", est, frames, obs, jr, placed, truth)
        ready = r.ready.copy()
        ready[ARM_DOF:] = p.segments[0].gripper
        way = seams.transit(robot, robot.qpos, ready, est.scene)  # from the rest pose, clear of what was seen
        if way is None:
            return _finish(progress, rule, "unreachable", est, frames, obs, jr, placed, truth)
        failure = follow_joints(robot, way, p.segments[0].gripper, read_progress, progress, recorder, record_every,
                                rule.max_steps)
        if failure:
            return _finish(progress, rule, failure, est, frames, obs, jr, placed, truth)
        failure = seams.execute(scene, robot, p, read_progress, progress, ep.link, recorder, record_every, still,
                                rule.max_steps - len(progress), r.path)
        for offset in seams.grasp_retries:
            if failure != "no grasp":
                break
            again = retry_plan(p, pose_matrix(robot.tcp_pose()), offset)
            failure = seams.execute(scene, robot, again, read_progress, progress, ep.link, recorder, record_every,
                                    still, rule.max_steps - len(progress))
        return _finish(progress, rule, failure, est, frames, obs, jr, placed, truth)
    except Exception as exc:  # noqa: BLE001 - any crash inside an episode is that episode's failure
        log.warning("episode %s %s %s: %s\n%s", Path(ep.folder).name, ep.link, ep.task, exc, traceback.format_exc())
        return _finish(progress, rule, "simulation error", est, frames, obs, jr, placed, truth)
    finally:
        if scene is not None:
            scene.close()


def _finish(progress: list[float], rule: SuccessRule, failure: str, est: PartEstimate | None,
            frames: list[np.ndarray], obs: Observation | None, joint: JointRange,
            placed: tuple[np.ndarray | None, float], truth: np.ndarray | None = None) -> EpisodeResult:
    trace = np.asarray(progress, np.float64)
    offset = float(np.linalg.norm(est.box.t - truth)) if est is not None and truth is not None else float("nan")
    return EpisodeResult(judge(trace, joint, rule, failure), trace, est, frames, obs, joint, *placed,
                         estimate_offset=offset)


