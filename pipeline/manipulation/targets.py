"""A part's pose as a policy sees it (docs/conventions.md §11).

A `PartEstimate` is everything a policy may use: the target part's box (world metres), its joint by the class recipe
(`pipeline.assets.recipes.joint_from_box`) and, for drawers and doors, the fixed handle mounted on it, if one was
found (`attach_handle`). The oracle builds it from the annotation, a perception method from the network's
predictions (`pipeline.manipulation.perception_loop`), both through `part_estimate.estimate`; the policies cannot
tell which.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.assets.taxonomy import PART_BY_NAME

HANDLE_CLASSES = (PART_BY_NAME["line_fixed_handle"].id, PART_BY_NAME["round_fixed_handle"].id)
HANDLE_REACH = 0.08
"""metres: a handle belongs to a drawer or door when its centre lies within the part's box grown by this along the
box's outward axis (and 1 cm along the others)"""


@dataclass
class Box:
    """An oriented box: R (3,3) part axes as columns, t (3,) centre, size (3,) edge lengths, metres; `points`
    (N,3) the observed points of the part in the same frame, when known (`pipeline.manipulation.observed`)."""

    R: np.ndarray
    t: np.ndarray
    size: np.ndarray
    points: np.ndarray | None = None

    def transformed(self, T: np.ndarray, scale: float = 1.0) -> Box:
        """The box (and its points) scaled by `scale` about the origin, then moved by the rigid T (4,4)."""
        pts = None if self.points is None else (scale * self.points) @ T[:3, :3].T + T[:3, 3]
        return Box(T[:3, :3] @ self.R, T[:3, :3] @ (scale * self.t) + T[:3, 3], scale * self.size, pts)


@dataclass
class PartEstimate:
    """The target part as a policy sees it: its class id, box, joint (type, unit axis, a point on the axis; positive
    motion opens / pulls out / presses / lifts), its handle's box (or None) and the observed points around it."""

    part_class: int
    box: Box
    handle: Box | None
    joint_type: str
    joint_axis: np.ndarray
    joint_origin: np.ndarray
    scene: np.ndarray | None = None
    """(M,3) world points the camera saw around the part (`observed.scene_points`), which the hand must clear;
    None when not known"""


MISS_ABSENT, MISS_FAR = "no ", "nearest "
"""how a `PerceptionMiss.reason` starts: no instance of the task's class predicted; the nearest one too far"""


@dataclass(frozen=True)
class PerceptionMiss:
    """What an estimator returns when it finds no target: why, in words (what the network predicted instead)."""

    reason: str


def attach_handle(part: Box, handles: Sequence[Box], outward: int) -> Box | None:
    """The handle among `handles` (boxes) whose centre lies in `part`'s box grown by `HANDLE_REACH` on its outward
    side (box column `outward`, `TaskSpec.outward_axis`; 1 cm elsewhere); the nearest to the part's outward face
    when several do. None when none does."""
    k = outward
    grow = np.full(3, 0.01)
    grow[k] = HANDLE_REACH
    best, best_d = None, np.inf
    for h in handles:
        local = part.R.T @ (h.t - part.t)
        if np.all(np.abs(local) <= part.size / 2 + grow) and local[k] > 0:
            d = abs(local[k] - part.size[k] / 2)
            if d < best_d:
                best, best_d = h, d
    return best
