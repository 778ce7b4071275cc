"""The target part's estimate from boxes (docs/conventions.md §11): a box of the task's class and the candidate
handle boxes -> the `PartEstimate` a policy plans on, the same for the oracle (annotated boxes), a noisy oracle and
a network (predicted boxes)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.assets.recipes import joint_from_box
from pipeline.manipulation.observed import align_to, refine, refine_bar
from pipeline.manipulation.targets import Box, PartEstimate, attach_handle
from pipeline.manipulation.task_spec import task_spec


def estimate(part_class: int, box: Box, handles: Sequence[Box], task: str) -> PartEstimate:
    """A PartEstimate from a box (world metres) of the task's class and the candidate handle boxes (same frame).
    Boxes that carry their observed points are first corrected by them (`observed.refine`; a hinge handle's by
    its plane and bar, `observed.refine_bar`, where the task's spec says so; a fixed handle after turning it onto
    the refined part's axes, `observed.align_to`), so the joint and the handle attachment follow what the camera
    saw. ValueError for a class without a joint."""
    spec = task_spec(task)
    if spec.refine_bar:
        box = refine_bar(box)
    else:
        box = refine(box, box.R[:, spec.outward_axis])
        facing = box.R[:, spec.outward_axis]  # a handle is mounted on the part: it shares the refined part's axes
        handles = [refine(align_to(h, box.R), facing, turn_to_face=False) for h in handles]
    jtype, axis, origin = joint_from_box(int(part_class), box.R, box.t, box.size)
    if axis is None or origin is None:
        raise ValueError(f"part class {part_class} has no joint to act on")
    handle = attach_handle(box, handles, spec.outward_axis) if spec.handles else None
    return PartEstimate(int(part_class), box, handle, jtype, np.asarray(axis, np.float64),
                        np.asarray(origin, np.float64))
