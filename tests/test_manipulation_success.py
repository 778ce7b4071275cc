"""Success detection of manipulation episodes on hand-set progress traces (`pipeline.manipulation.success`)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.manipulation.success import JointRange, SuccessRule, judge, pad_progress

DRAWER = JointRange(0.4, revolute=False)
"""a 40 cm drawer slide"""
DOOR = JointRange(np.pi / 2, revolute=True)
BUTTON = JointRange(0.0036, revolute=False)
"""a Remote's button: 3.6 mm of travel"""


def _ramp(to: float, steps: int = 200, hold: int = 50) -> np.ndarray:
    return np.r_[np.linspace(0.0, to, steps), np.full(hold, to)]


def test_89_percent_fails_and_91_succeeds() -> None:
    low, high = judge(_ramp(0.89), DRAWER), judge(_ramp(0.91), DRAWER)
    assert not low.success and low.failure == "not far enough" and low.final_progress == pytest.approx(0.89)
    assert high.success and high.failure == "" and high.steps == 250


def test_overshoot_then_settle() -> None:
    settle_above = np.r_[_ramp(0.97, hold=0), np.linspace(0.97, 0.93, 30), np.full(40, 0.93)]
    settle_below = np.r_[_ramp(0.97, hold=0), np.linspace(0.97, 0.85, 30), np.full(40, 0.85)]
    assert judge(settle_above, DRAWER).success
    assert judge(settle_below, DRAWER).failure == "not far enough"


def test_still_moving_at_the_end() -> None:
    moving = np.linspace(0, 0.95, 300)  # reaches 95 % while sliding out at 0.32 % of 40 cm a step: 6.4 cm/s
    out = judge(moving, DRAWER)
    assert not out.success and out.failure == "still moving"
    assert judge(np.r_[moving, np.full(25, 0.95)], DRAWER).success  # the same after a stop
    assert judge(np.r_[moving, np.full(5, 0.95)], DRAWER).failure == "still moving"  # a stop shorter than settle_steps
    swinging = np.r_[_ramp(0.95), 0.95 + 0.03 * np.sin(np.arange(25) * 0.7)]  # a door swinging ±2.7° at 1.5 Hz
    assert judge(swinging, DOOR).failure == "still moving"
    assert judge(_ramp(0.95), DOOR).success


def test_stillness_is_an_absolute_joint_speed() -> None:
    """A pressed button bouncing between 0.909 and 1.0 of its 3.6 mm travel (0.33 mm a step) is at rest; the same
    fractions on a 40 cm drawer (3.6 cm a step) are not. The old rule (a fraction of the range per step) failed the
    button and would pass a slow drift of any part in proportion to its range."""
    bounce = np.r_[np.linspace(0, 1.0, 60), np.tile([1.0, 0.909], 15)]
    assert judge(bounce, BUTTON).success
    assert judge(bounce, DRAWER).failure == "still moving"
    creep = np.r_[_ramp(0.92), 0.92 + np.arange(1, 26) * 2e-3]  # 2e-3 of the range a step: 4 cm/s on the drawer
    assert judge(creep, DRAWER).failure == "still moving"
    assert judge(creep, BUTTON).success  # 0.36 mm/s: the button is at rest


def test_the_step_limit_is_1000_exactly() -> None:
    exact = np.r_[np.linspace(0, 0.95, 980), np.full(20, 0.95)]
    assert len(exact) == 1000 and judge(exact, DRAWER).success
    long = np.r_[exact, [0.95]]
    assert judge(long, DRAWER).failure == "too many steps" and judge(long, DRAWER).steps == 1001
    assert judge(long, DRAWER, SuccessRule(max_steps=1100)).success
    short = np.linspace(0, 0.5, 1000)  # the control loop's budget ran out with the part half open
    assert judge(short, DRAWER, failure="too many steps").failure == "too many steps"


def test_a_nan_or_a_flung_part_is_a_simulation_error() -> None:
    for broken in (np.r_[_ramp(0.95), np.nan], np.r_[_ramp(0.5), np.nan, _ramp(0.95)], np.r_[_ramp(0.95), 7.0]):
        out = judge(broken, DRAWER)
        assert not out.success and out.failure == "simulation error", broken[-3:]
    # reported by the scene: never a success, even with a trace that would pass
    assert judge(_ramp(0.95), DRAWER, failure="simulation error").failure == "simulation error"
    assert judge(_ramp(0.95), DRAWER, failure="arm blocked").success  # other reasons yield to the rule
    moving = np.linspace(0, 0.95, 300)
    assert judge(moving, DRAWER, failure="ik failure").failure == "ik failure"  # why it stopped, not "still moving"


def test_padding_and_given_failures() -> None:
    trace = pad_progress(_ramp(0.95), 1000)
    assert trace.shape == (1000,) and np.isnan(trace[250:]).all() and np.array_equal(trace[:250], _ramp(0.95))
    assert judge(_ramp(0.2), DRAWER, failure="slipped").failure == "slipped"
    assert judge(np.zeros(0), DRAWER, failure="perception miss").failure == "perception miss"
    with pytest.raises(ValueError, match="unknown failure"):
        judge(_ramp(0.95), DRAWER, failure="bad luck")
