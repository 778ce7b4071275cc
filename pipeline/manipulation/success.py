"""Success of a manipulation episode from the target part's progress (docs/conventions.md §11), as the seed defines
it: the part moves through at least 90 % of its motion range within 1,000 control steps and comes to a stable stop.

progress (T,) is the fraction of the part's motion range at each control step (0 closed / released, 1 fully open /
pressed), as recorded (no padding). Success needs all of:
- the episode ended within `max_steps` control steps (T ≤ max_steps);
- the part's final progress is at least `min_progress` (0.9): an overshoot that falls back below it fails, one that
  settles above it succeeds;
- a stable stop over the last `settle_steps` steps (0.4 s): the joint's speed at every step below ManiSkill3's
  OpenCabinetDrawer limits (`max_linear_speed` 0.1 m/s prismatic, `max_angular_speed` 1 rad/s revolute), and its
  mean speed over the window (net motion / 0.4 s) below `max_linear_drift` 0.01 m/s or `max_angular_drift`
  0.05 rad/s. The speeds are absolute joint speeds (m/s, rad/s), so a button with 3.6 mm of travel is judged by
  the same speed as a drawer with 40 cm: a pressed button bouncing between 0.909 and 1.0 of its travel is at rest,
  a drawer still sliding out at 6 cm/s (which ManiSkill3's limit alone would pass) is not. The hold before the
  judge ends by the same test (`SuccessRule.is_still`).

A NaN in the trace, or a part flung by the physics (progress outside `FLUNG`), is a "simulation error", never a
success.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.sim.franka import CONTROL_HZ

FAILURES = ("", "no grasp", "slipped", "arm blocked", "ik failure", "unreachable", "perception miss",
            "not far enough", "still moving", "too many steps", "simulation error")
"""failure reasons an episode records ('' on success). The policy and scene layers set 'no grasp' … 'perception
miss', the control loop 'too many steps' (its step budget ran out before the plan ended) and 'simulation error'
(an exception, a NaN, a flung part); `judge` the rest. 'arm blocked': the hand lags its target by more than the
tracking limit (something stops it; not a contact the simulator reports)."""
FLUNG = (-0.5, 1.5)
"""progress outside this interval (half a range beyond a joint limit) is the physics failing, not motion"""


@dataclass(frozen=True)
class JointRange:
    """The target joint's motion range: `span` its length (metres prismatic, radians revolute)."""

    span: float
    revolute: bool


@dataclass(frozen=True)
class SuccessRule:
    min_progress: float = 0.9
    max_steps: int = 1000
    settle_steps: int = 20
    max_linear_speed: float = 0.1
    """m/s: a prismatic joint at rest (ManiSkill3's OpenCabinetDrawer link speed)"""
    max_angular_speed: float = 1.0
    """rad/s: a revolute joint at rest (ManiSkill3's)"""
    max_linear_drift: float = 0.01
    """m/s: mean speed over the settle window of a prismatic joint at rest"""
    max_angular_drift: float = 0.05
    """rad/s: mean speed over the settle window of a revolute joint at rest"""
    control_hz: float = CONTROL_HZ

    def joint_speeds(self, progress: np.ndarray, joint: JointRange) -> np.ndarray:
        """(T-1,) absolute joint speed between control steps (m/s or rad/s) of a progress trace (T,)."""
        return np.abs(np.diff(np.asarray(progress, np.float64))) * abs(joint.span) * self.control_hz

    def is_still(self, progress: np.ndarray, joint: JointRange) -> bool:
        """True when, over the last `settle_steps` steps of the trace (T,), the joint moved slower than the speed
        limit at every step and its net motion over the window is below the drift limit."""
        p = np.asarray(progress, np.float64)
        if len(p) < self.settle_steps + 1:
            return False
        window = p[-(self.settle_steps + 1):]
        speed, drift = ((self.max_angular_speed, self.max_angular_drift) if joint.revolute
                        else (self.max_linear_speed, self.max_linear_drift))
        mean = abs(window[-1] - window[0]) * abs(joint.span) * self.control_hz / self.settle_steps
        return bool(np.all(self.joint_speeds(window, joint) < speed) and mean < drift)


@dataclass(frozen=True)
class Outcome:
    success: bool
    steps: int
    final_progress: float
    failure: str


def broken(progress: np.ndarray) -> bool:
    """True when a trace (T,) holds a NaN or a value outside `FLUNG`: the simulation failed."""
    p = np.asarray(progress, np.float64)
    return bool(np.isnan(p).any() or np.any((p < FLUNG[0]) | (p > FLUNG[1])))


def judge(progress: np.ndarray, joint: JointRange, rule: SuccessRule = SuccessRule(), failure: str = "") -> Outcome:
    """The outcome of an episode from its recorded progress trace (T,) of the target `joint`. `failure`: a reason
    the episode already has (set by the policy or the scene, e.g. 'ik failure'); it is kept when the part did not
    get far enough or is not at rest (the episode stopped for that reason), and an episode that nevertheless
    succeeded by the rule succeeds, unless the simulation failed
    (`failure` 'simulation error', or `broken`)."""
    if failure not in FAILURES:
        raise ValueError(f"unknown failure reason {failure!r}; choose one of {FAILURES}")
    p = np.asarray(progress, np.float64)
    steps = len(p)
    final = float(p[-1]) if steps else float("nan")
    if failure == "simulation error" or broken(p):
        return Outcome(False, steps, final, "simulation error")
    if steps == 0:
        return Outcome(False, 0, final, failure or "not far enough")
    if steps > rule.max_steps:
        return Outcome(False, steps, final, "too many steps")
    if final < rule.min_progress:
        return Outcome(False, steps, final, failure or "not far enough")
    if not rule.is_still(p, joint):
        return Outcome(False, steps, final, failure or "still moving")
    return Outcome(True, steps, final, "")


def pad_progress(progress: np.ndarray, length: int) -> np.ndarray:
    """(length,) float: the recorded trace (T,), NaN after its end (the store's `progress` (E, T) row)."""
    p = np.asarray(progress, np.float64)
    out = np.full(length, np.nan)
    out[: min(len(p), length)] = p[:length]
    return out
