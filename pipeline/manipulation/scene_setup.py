"""The oracle's scene of an episode, opened for a policy that acts on its own observations (the Where2act and
behaviour-cloning episodes): the object in the oracle's placement and scale, its start state and springs, the
target joint's range and progress reader; and the frame such an episode runs in (`run_in_oracle_scene`: open,
act, judge, close, a crash inside being the episode's 'simulation error')."""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.manipulation.episode import Episode, EpisodeResult, progress_reader
from pipeline.manipulation.episode_scene import EpisodeScene, Observation, joint_of_link
from pipeline.manipulation.start_state import (
    button_springs,
    episode_scale,
    motion_sign,
    object_boxes,
    object_points,
    start_qpos,
)
from pipeline.manipulation.success import JointRange, SuccessRule, judge

log = logging.getLogger(__name__)


@dataclass
class OracleScene:
    """An open scene (close it), its target joint's range and a reader of the target's progress now."""

    scene: EpisodeScene
    joint: JointRange
    read_progress: Callable[[], float]
    observation: Observation | None = None
    """the episode's first observation, once the policy's loop has taken it"""


def open_oracle_scene(ep: Episode) -> OracleScene:
    """The scene of `ep` in the oracle's placement (`ep.placement`, required: ValueError without one), scaled as
    the oracle's episode scales the object; its lights cast no shadows (both policies read depth and segmentation
    alone, which shadows do not change: `episode_scene`)."""
    if ep.placement is None:
        raise ValueError("this episode runs in the oracle's scene: give its placement")
    info = read_object(Path(ep.folder))
    q0 = start_qpos(info)
    boxes = object_boxes(info, q0)
    cls, box = boxes[ep.link]
    T = np.asarray(ep.placement, np.float64).reshape(4, 4)
    scale = episode_scale(object_points(info, q0, boxes), boxes, ep.link, ep.task)
    scene = EpisodeScene(info, T, scale, q0, button_springs(info, boxes), shadows=False)  # the policies read no colour
    try:
        joint = joint_of_link(scene, ep.link)
        lo, hi = scene.joint_limits(joint.name)
        jr = JointRange(hi - lo, str(joint.type).startswith("revolute"))
        return OracleScene(scene, jr, progress_reader(scene, joint.name, motion_sign(info, ep.link, cls, box)))
    except Exception:
        scene.close()
        raise


def run_in_oracle_scene(ep: Episode, rule: SuccessRule, what: str,
                        act: Callable[[OracleScene, list[float]], str]) -> EpisodeResult:
    """An episode of a policy in the oracle's scene: `act(scene, progress)` runs the policy's loop, appending the
    target's progress per control step, and returns its failure reason ('' none); the trace is judged by `rule`.
    `ep.placement` is required (ValueError, before anything runs). Never raises for a failure inside the episode:
    an exception there (`what` names the policy in the log) is a 'simulation error'."""
    if ep.placement is None:
        raise ValueError(f"the {what} episode runs in the oracle's scene: give its placement")
    progress: list[float] = []
    opened: OracleScene | None = None
    try:
        opened = open_oracle_scene(ep)
        failure = act(opened, progress)
    except Exception as exc:  # noqa: BLE001 - any crash inside an episode is that episode's failure
        log.warning("%s episode %s %s %s: %s\n%s", what, Path(ep.folder).name, ep.link, ep.task, exc,
                    traceback.format_exc())
        failure = "simulation error"
    finally:
        if opened is not None:
            opened.scene.close()
    jr = opened.joint if opened is not None else JointRange(1.0, False)
    trace = np.asarray(progress, np.float64)
    return EpisodeResult(judge(trace, jr, rule, failure), trace, None, [],
                         opened.observation if opened is not None else None, jr, ep.placement, float("nan"))

