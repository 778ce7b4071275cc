"""Success of a manipulation episode from the target part's progress (docs/conventions.md §11), as the seed defines
it: the part moves through at least 90 % of its motion range within 1,000 control steps and comes to a stable stop.

progress (T,) is the fraction of the part's motion range at each control step (0 closed / released, 1 fully open /
pressed), NaN after the episode ended. Success needs all of:
- the episode ended within `max_steps` control steps (T ≤ max_steps, counting the steps recorded before the NaNs);
- the part's final progress is at least `min_progress` (0.9): an overshoot that falls back below it fails, one that
  settles above it succeeds;
- a stable stop: over the last `settle_steps` steps the progress changed by less than `max_speed` per step
  (fraction of the range per control step), so a part still moving at the end fails.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FAILURES = ("", "no grasp", "slipped", "collision", "ik failure", "unreachable", "perception miss", "not far enough",
            "still moving", "too many steps", "simulation error")
"""failure reasons an episode records ('' on success); the policy and scene layers set the first ones, `judge` the
last four"""


@dataclass(frozen=True)
class SuccessRule:
    min_progress: float = 0.9
    max_steps: int = 1000
    settle_steps: int = 20
    max_speed: float = 1e-3
    """fraction of the motion range per control step"""


@dataclass(frozen=True)
class Outcome:
    success: bool
    steps: int
    final_progress: float
    failure: str


def recorded(progress: np.ndarray) -> np.ndarray:
    """The recorded prefix of a progress trace (T,): everything before the first NaN."""
    p = np.asarray(progress, np.float64)
    nan = np.flatnonzero(np.isnan(p))
    return p[: nan[0]] if len(nan) else p


def judge(progress: np.ndarray, rule: SuccessRule = SuccessRule(), failure: str = "") -> Outcome:
    """The outcome of an episode from its progress trace (T,) (NaN-padded after the end). `failure`: a reason the
    episode already has (set by the policy or the scene, e.g. 'ik failure'); it is kept when the part did not get
    far enough, and an episode that nevertheless succeeded by the rule succeeds."""
    if failure not in FAILURES:
        raise ValueError(f"unknown failure reason {failure!r}; choose one of {FAILURES}")
    p = recorded(progress)
    steps = len(p)
    if steps == 0:
        return Outcome(False, 0, float("nan"), failure or "not far enough")
    final = float(p[-1])
    if steps > rule.max_steps:
        return Outcome(False, steps, final, "too many steps")
    if final < rule.min_progress:
        return Outcome(False, steps, final, failure or "not far enough")
    tail = p[-(rule.settle_steps + 1):]
    if len(tail) < rule.settle_steps + 1 or float(np.max(np.abs(np.diff(tail)))) >= rule.max_speed:
        return Outcome(False, steps, final, "still moving")
    return Outcome(True, steps, final, "")


def pad_progress(progress: np.ndarray, length: int) -> np.ndarray:
    """(length,) float: the recorded trace, NaN after its end (the store's `progress` (E, T) row)."""
    p = recorded(progress)
    out = np.full(length, np.nan)
    out[: min(len(p), length)] = p[:length]
    return out
