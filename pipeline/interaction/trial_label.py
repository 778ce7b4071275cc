"""The label of one interaction trial (Where2act's rule, Mo et al. 2021, restated for this project's tasks).

A trial is positive when all of:
- it ran: the arm reached the contact and followed the primitive (no IK failure, blocked arm, unreachable start or
  simulation error; `INVALID`);
- the target part's joint moved by more than `abs_motion` (metres prismatic, radians revolute) or by more than
  `rel_motion` of its range;
- for a pull, the touched point (carried with the part's link) moved along the intended direction, the reverse of
  the approach: the cosine between its displacement and −approach above `min_cosine`. A push is judged by the
  motion alone, as Where2act judges its pushes (from a closed start a push can only move a part that gives way
  along the push: a button).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRIMITIVES = ("pull", "push")
INVALID = ("ik failure", "arm blocked", "unreachable", "simulation error", "too many steps")
"""failure reasons (`success.FAILURES`) of a trial that did not run as planned: never positive"""


@dataclass(frozen=True)
class LabelRule:
    """Thresholds of `label_trial` (Where2act's: 0.01 absolute, half the range, cosine 0.5)."""

    abs_motion: float = 0.01
    rel_motion: float = 0.5
    min_cosine: float = 0.5


WHERE2ACT = LabelRule()


@dataclass(frozen=True)
class TrialOutcome:
    """What one trial measured. `q_start`, `q_end`: the target joint's position before and after (metres or
    radians); `q_span`: its range's length; `touch_start`, `touch_end` (3,): the contact point in the world before
    the motion and the same point of the part's link after it (metres); `approach` (3,): the gripper's approach
    direction at the contact (unit, world, into the surface); `failure`: the control loop's reason ('' when the
    primitive ran to its end)."""

    primitive: str
    q_start: float
    q_end: float
    q_span: float
    touch_start: np.ndarray
    touch_end: np.ndarray
    approach: np.ndarray
    failure: str = ""

    def __post_init__(self) -> None:
        if self.primitive not in PRIMITIVES:
            raise ValueError(f"unknown primitive {self.primitive!r}; choose one of {PRIMITIVES}")


def moved(outcome: TrialOutcome, rule: LabelRule = WHERE2ACT) -> bool:
    """The joint moved by more than the rule's absolute or relative threshold."""
    dq = abs(outcome.q_end - outcome.q_start)
    return bool(dq > rule.abs_motion or dq / max(outcome.q_span, 1e-8) > rule.rel_motion)


def direction_cosine(outcome: TrialOutcome) -> float:
    """Cosine between the touched point's displacement and the primitive's intended direction (−approach for a
    pull, +approach for a push); NaN when the point did not move."""
    d = np.asarray(outcome.touch_end, np.float64) - np.asarray(outcome.touch_start, np.float64)
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return float("nan")
    a = np.asarray(outcome.approach, np.float64)
    intended = -a if outcome.primitive == "pull" else a
    return float(d @ intended / (n * np.linalg.norm(intended)))


def label_trial(outcome: TrialOutcome, rule: LabelRule = WHERE2ACT) -> bool:
    """True when the trial is a positive (the module's rule)."""
    if outcome.failure in INVALID or not moved(outcome, rule):
        return False
    if outcome.primitive == "push":
        return True
    c = direction_cosine(outcome)
    return bool(np.isfinite(c) and c > rule.min_cosine)
