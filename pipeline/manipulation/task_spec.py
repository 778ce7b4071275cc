"""One registered spec per manipulation task (docs/conventions.md §11), in the manner of ManiSkill3's registered
task classes: everything the pipeline knows about a task in one place, read by the candidates, the start state,
the placement, the estimate, the policy and the judge.

Every task starts with its target part at the closed (released) end of its joint range (the object's other parts:
`start_state.start_qpos`). Its progress is the fraction of that range covered along the task's motion (opens,
pulls out, lifts, presses); success is `success.SuccessRule` on that progress (at least `min_progress`, then at
rest). A new task is a `TaskSpec` passed to `register_task`, with a policy in `pipeline.manipulation.policies`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.policies import (
    Plan,
    manipulate_handle,
    open_door,
    open_drawer,
    press_button,
)
from pipeline.manipulation.targets import PartEstimate


@dataclass(frozen=True)
class TaskSpec:
    """A manipulation task."""

    name: str
    part_class: int
    """the class id of the part it acts on"""
    outward_axis: int
    """the column of the part's box that points out of the object, towards the arm (drawers pull along x; the
    other parts face along z)"""
    reach_point: tuple[float, float, float]
    """world position (metres) the placement puts the middle of the grasp point's planned path at: inside the
    Panda's reach (0.855 m) with room for the part's motion towards the arm (`placement.reach_point` raises it
    for a grasp approached with the hand level)"""
    policy: Callable[[PartEstimate], Plan | list[Plan]]
    """the estimate -> its plan, or its plans, the preferred first (`pipeline.manipulation.policies`)"""
    handles: bool = False
    """a fixed handle mounted on the part is where it is gripped (`targets.attach_handle`)"""
    refine_bar: bool = False
    """the observed points refine the box as a hinge handle's plane and bar (`observed.refine_bar`), not as a
    face (`observed.refine`)"""
    radial_facing: bool = False
    """where the hand's mean approach is near vertical, the placement turns the mean direction from the hinge to
    the grasp point to the arm (a door's edge pinched from above: `start_state.facing_arm`)"""
    max_swing_radius: float | None = None
    """metres: the largest swing radius (farthest box corner from the hinge axis) kept; larger parts are scaled
    down to it (`placement.swing_scale`); None: no limit"""
    min_progress: float = 0.9
    """the fraction of the range a success reaches (the seed's 90 %; `success.SuccessRule.min_progress`)"""

    def plans(self, est: PartEstimate) -> list[Plan]:
        """The task's plans for the estimate, the preferred first (an episode runs the first the arm can follow:
        `roll_out.best_plan`)."""
        out = self.policy(est)
        return out if isinstance(out, list) else [out]


TASK_SPECS: dict[str, TaskSpec] = {}
"""task name -> its spec, in registration order"""


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add `spec` to `TASK_SPECS`; ValueError when a task of that name is already registered."""
    if spec.name in TASK_SPECS:
        raise ValueError(f"task {spec.name!r} is already registered")
    TASK_SPECS[spec.name] = spec
    return spec


def task_spec(name: str) -> TaskSpec:
    """The registered spec of task `name`; ValueError naming the registered tasks for any other."""
    try:
        return TASK_SPECS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; registered: {', '.join(TASK_SPECS)}") from None


def plans(task: str, est: PartEstimate) -> list[Plan]:
    """`TaskSpec.plans` of the task."""
    return task_spec(task).plans(est)


def plan(task: str, est: PartEstimate) -> Plan:
    """The preferred plan of `task` for the estimate."""
    return plans(task, est)[0]


register_task(TaskSpec("open_drawer", PART_BY_NAME["slider_drawer"].id, 0, (0.58, 0.0, 0.35), open_drawer,
                       handles=True))
# A door's swing radius limit: the Panda follows a door's 1.55 rad arc about a hinge standing in front of it only
# up to about 0.5 m (the generated test doors open at 0.28-0.53 m and fail from 0.61 m up; a room door is 0.9-1 m).
register_task(TaskSpec("open_door", PART_BY_NAME["hinge_door"].id, 2, (0.62, 0.0, 0.4), open_door, handles=True,
                       radial_facing=True, max_swing_radius=0.5))
register_task(TaskSpec("manipulate_handle", PART_BY_NAME["hinge_handle"].id, 2, (0.5, 0.0, 0.3), manipulate_handle,
                       refine_bar=True))
register_task(TaskSpec("press_button", PART_BY_NAME["slider_button"].id, 2, (0.55, 0.0, 0.3), press_button))
