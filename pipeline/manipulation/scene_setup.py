"""The oracle's scene of an episode, opened for a policy that acts on its own observations (the Where2act and
behaviour-cloning episodes): the object in the oracle's placement and scale, its start state and springs, the
target joint's range and progress reader."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.manipulation.episode import Episode, progress_reader
from pipeline.manipulation.episode_scene import EpisodeScene, joint_of_link
from pipeline.manipulation.start_state import (
    button_springs,
    episode_scale,
    motion_sign,
    object_boxes,
    object_points,
    start_qpos,
)
from pipeline.manipulation.success import JointRange


@dataclass
class OracleScene:
    """An open scene (close it), its target joint's range and a reader of the target's progress now."""

    scene: EpisodeScene
    joint: JointRange
    read_progress: Callable[[], float]


def open_oracle_scene(ep: Episode) -> OracleScene:
    """The scene of `ep` in the oracle's placement (`ep.placement`, required: ValueError without one), scaled as
    the oracle's episode scales the object."""
    if ep.placement is None:
        raise ValueError("this episode runs in the oracle's scene: give its placement")
    info = read_object(Path(ep.folder))
    q0 = start_qpos(info)
    boxes = object_boxes(info, q0)
    cls, box = boxes[ep.link]
    T = np.asarray(ep.placement, np.float64).reshape(4, 4)
    scale = episode_scale(object_points(info, q0, boxes), boxes, ep.link, ep.task)
    scene = EpisodeScene(info, T, scale, q0, button_springs(info, boxes))
    try:
        joint = joint_of_link(scene, ep.link)
        lo, hi = scene.joint_limits(joint.name)
        jr = JointRange(hi - lo, str(joint.type).startswith("revolute"))
        return OracleScene(scene, jr, progress_reader(scene, joint.name, motion_sign(info, ep.link, cls, box)))
    except Exception:
        scene.close()
        raise
