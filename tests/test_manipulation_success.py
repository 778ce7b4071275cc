"""Success detection of manipulation episodes on hand-set progress traces (`pipeline.manipulation.success`)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.manipulation.success import SuccessRule, judge, pad_progress


def _ramp(to: float, steps: int = 200, hold: int = 50) -> np.ndarray:
    return np.r_[np.linspace(0.0, to, steps), np.full(hold, to)]


def test_89_percent_fails_and_91_succeeds() -> None:
    low, high = judge(_ramp(0.89)), judge(_ramp(0.91))
    assert not low.success and low.failure == "not far enough" and low.final_progress == pytest.approx(0.89)
    assert high.success and high.failure == "" and high.steps == 250


def test_overshoot_then_settle() -> None:
    settle_above = np.r_[_ramp(0.97, hold=0), np.linspace(0.97, 0.93, 30), np.full(40, 0.93)]
    settle_below = np.r_[_ramp(0.97, hold=0), np.linspace(0.97, 0.85, 30), np.full(40, 0.85)]
    assert judge(settle_above).success
    assert judge(settle_below).failure == "not far enough"


def test_still_moving_at_the_end() -> None:
    moving = np.r_[np.linspace(0, 0.95, 300)]  # reaches 95 % but is still opening at 0.3 % a step
    out = judge(moving)
    assert not out.success and out.failure == "still moving"
    assert judge(np.r_[moving, np.full(25, 0.95)]).success  # the same after a stop
    assert judge(np.r_[moving, np.full(5, 0.95)]).failure == "still moving"  # a stop shorter than settle_steps


def test_more_than_1000_steps() -> None:
    long = np.r_[np.linspace(0, 0.95, 990), np.full(20, 0.95)]
    assert judge(long).failure == "too many steps" and judge(long).steps == 1010
    assert judge(long, SuccessRule(max_steps=1100)).success


def test_nan_padding_and_given_failures() -> None:
    trace = pad_progress(_ramp(0.95), 1000)
    assert trace.shape == (1000,) and np.isnan(trace[250:]).all()
    assert judge(trace).success and judge(trace).steps == 250
    assert judge(pad_progress(_ramp(0.2), 1000), failure="slipped").failure == "slipped"
    assert judge(np.full(0, np.nan), failure="perception miss").failure == "perception miss"
    with pytest.raises(ValueError, match="unknown failure"):
        judge(trace, failure="bad luck")
