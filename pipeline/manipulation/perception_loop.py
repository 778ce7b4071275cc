"""Perception in the loop (docs/conventions.md §11): the episode's observation -> the target part's estimate, through
the same functions as the dataset and evaluation stages and nothing that reads a label.

observation -> `pipeline.geometry.sampling.sample_view` (SamplePoints' back-projection and farthest-point
sampling; foreground = pixels that see the object) -> `pipeline.perception.inputs.network_input` (unit ball) ->
`pipeline.evaluation.inference.predict_view` (the trained network) -> `fit_pose` per kept instance -> boxes in the
world (the camera pose is known to the robot) -> the instance of the task's part class nearest the task's reach
point (where the set-up put the target; `MAX_TARGET_DISTANCE`), with the handle boxes for drawers and doors
(`pipeline.manipulation.targets.estimate`). No such instance is a perception miss (`PerceptionMiss`, saying why:
no instance of the class, or the nearest one's distance).
"""

from __future__ import annotations

import numpy as np

from models.perception_net import PerceptionNet
from pipeline.assets.taxonomy import PART_NAMES
from pipeline.evaluation.inference import InferenceConfig, fit_pose, instance_centres, predict_view, resolve_hinges
from pipeline.geometry.sampling import sample_view
from pipeline.manipulation.episode import Episode, Estimator
from pipeline.manipulation.episode_scene import Observation
from pipeline.manipulation.part_estimate import estimate
from pipeline.manipulation.placement import reach_point
from pipeline.manipulation.targets import HANDLE_CLASSES, MISS_ABSENT, MISS_FAR, Box, PartEstimate, PerceptionMiss
from pipeline.manipulation.task_spec import plan, task_spec
from pipeline.perception.inputs import network_input
from pipeline.seeding import derive_seed
from pipeline.skip import SkipObject

MAX_TARGET_DISTANCE = 0.45
"""metres: a predicted part of the task's class farther than this from the reach point is not the target"""


def world_boxes(obs: Observation, net: PerceptionNet, cfg: InferenceConfig, n_points: int, seed: int,
                device: str = "cpu") -> list[tuple[int, float, Box]]:
    """(class id, score, world Box) of every predicted instance with a successful pose fit. ValueError for an
    observation from a scene without shadows (`Observation.shadows`): the network reads its colours."""
    if not obs.shadows:
        raise ValueError("the network reads the observation's colours, lit as the render stage lights them: take it "
                         "in a scene with shadows (EpisodeScene(shadows=True))")
    try:
        s = sample_view(obs.depth, obs.K, obs.rgb, obs.link_seg, n_points)
    except SkipObject:
        return []
    xyz, rgb = network_input(s["xyz"], s["rgb"], s["center"], float(s["radius"]))
    pred = predict_view(net, xyz, rgb, cfg, device)
    R_c, t_c = obs.cam2world[:3, :3], obs.cam2world[:3, 3]
    out = []
    poses = resolve_hinges([fit_pose(pred.npcs[mask], xyz[mask], int(cls), s["center"], float(s["radius"]), cfg,
                                     derive_seed(seed, "manipulation", f"pose/{k}"))
                            for k, (mask, cls) in enumerate(zip(pred.masks, pred.classes, strict=True))],
                           pred.classes, instance_centres(pred.masks, np.asarray(s["xyz"], np.float64)), cfg)
    for k, (mask, cls, pose) in enumerate(zip(pred.masks, pred.classes, poses, strict=True)):
        if pose.ok:
            seen = np.asarray(s["xyz"], np.float64)[mask] @ R_c.T + t_c  # the instance's observed points
            out.append((int(cls), float(pred.scores[k]), Box(R_c @ pose.R, R_c @ pose.t + t_c, pose.size, seen)))
    return out


def choose_target(boxes: list[tuple[int, float, Box]], task: str) -> PartEstimate | PerceptionMiss:
    """The estimate of the task's part among predicted world boxes: the nearest of its class to its reach point (`reach_point`),
    within `MAX_TARGET_DISTANCE`; a `PerceptionMiss` saying what was predicted when there is none."""
    cls = task_spec(task).part_class
    cands = [b for c, _, b in boxes if c == cls]
    if not cands:
        return PerceptionMiss(f"{MISS_ABSENT}{_name(cls)} among {len(boxes)} instances{_classes(boxes)}")
    handles = [b for c, _, b in boxes if c in HANDLE_CLASSES]
    ests = [estimate(cls, b, handles, task) for b in cands]
    d = [float(np.linalg.norm(e.box.t - reach_point(task, plan(task, e).grasp[:3, 2]))) for e in ests]
    i = int(np.argmin(d))
    if d[i] > MAX_TARGET_DISTANCE:
        return PerceptionMiss(f"{MISS_FAR}of {len(cands)} {_name(cls)} {d[i]:.2f} m from the reach point "
                              f"(limit {MAX_TARGET_DISTANCE} m)")
    return ests[i]


def _name(cls: int) -> str:
    return PART_NAMES[cls] if 0 <= cls < len(PART_NAMES) else f"class {cls}"


def _classes(boxes: list[tuple[int, float, Box]]) -> str:
    """' (2 hinge_door, 1 slider_button)': the predicted classes and their counts; '' for none."""
    if not boxes:
        return ""
    ids, counts = np.unique([c for c, _, _ in boxes], return_counts=True)
    return " (" + ", ".join(f"{n} {_name(int(c))}" for c, n in zip(ids, counts, strict=True)) + ")"


def network_estimator(net: PerceptionNet, cfg: InferenceConfig, n_points: int, device: str = "cpu") -> Estimator:
    """An `Estimator` for `run_episode` from a trained network."""

    def estimator(obs: Observation, ep: Episode) -> PartEstimate | PerceptionMiss:
        return choose_target(world_boxes(obs, net, cfg, n_points, ep.seed, device), ep.task)

    return estimator
