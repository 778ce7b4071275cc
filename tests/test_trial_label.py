"""The interaction trials' labeller (`pipeline.interaction.trial_label`) on hand-made trials: moved, not moved,
wrong direction, a failed run, a push."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.interaction.trial_label import LabelRule, TrialOutcome, direction_cosine, label_trial, moved

APPROACH = np.array([-1.0, 0.0, 0.0])
"""the hand approaches a drawer front facing +x: a pull moves the touched point along +x"""


def trial(dq: float, displacement: tuple[float, float, float], primitive: str = "pull", span: float = 0.4,
          failure: str = "") -> TrialOutcome:
    start = np.array([0.5, 0.0, 0.3])
    return TrialOutcome(primitive, 0.0, dq, span, start, start + np.asarray(displacement), APPROACH, failure)


def test_a_pull_that_opens_the_drawer_along_the_pull_is_positive() -> None:
    t = trial(0.12, (0.12, 0.0, 0.0))
    assert moved(t) and direction_cosine(t) == pytest.approx(1.0)
    assert label_trial(t)


def test_a_part_that_did_not_move_is_negative() -> None:
    assert not label_trial(trial(0.004, (0.004, 0.0, 0.0)))
    assert not label_trial(trial(0.0, (0.0, 0.0, 0.0)))


def test_the_relative_threshold_counts_a_short_joint() -> None:
    """A 6 mm button travel moved by 4 mm: below 1 cm, above half its range."""
    t = trial(0.004, (-0.004, 0.0, 0.0), primitive="push", span=0.006)
    assert moved(t) and label_trial(t)
    assert not moved(t, LabelRule(rel_motion=0.9))


def test_a_pull_that_moves_the_point_sideways_or_back_is_negative() -> None:
    sideways = trial(0.1, (0.02, 0.1, 0.0))  # cosine 0.2
    assert direction_cosine(sideways) == pytest.approx(0.02 / np.hypot(0.02, 0.1))
    assert not label_trial(sideways)
    assert not label_trial(trial(0.1, (-0.1, 0.0, 0.0)))  # against the pull
    assert label_trial(sideways, LabelRule(min_cosine=0.1))


def test_a_push_is_judged_by_the_motion_alone() -> None:
    assert label_trial(trial(0.05, (0.0, 0.05, 0.0), primitive="push"))
    assert not label_trial(trial(0.001, (0.0, 0.001, 0.0), primitive="push"))


@pytest.mark.parametrize("failure", ["ik failure", "arm blocked", "unreachable", "simulation error",
                                     "too many steps"])
def test_a_trial_that_did_not_run_as_planned_is_negative_even_when_the_part_moved(failure: str) -> None:
    assert not label_trial(trial(0.12, (0.12, 0.0, 0.0), failure=failure))


def test_a_missed_grasp_that_still_moved_the_part_counts() -> None:
    """Where2act labels what the part did: a pull whose fingers closed on nothing moved nothing, but one that
    dragged the part along its pull is a positive whatever the grip check said."""
    assert label_trial(trial(0.05, (0.05, 0.0, 0.0), failure="no grasp"))


def test_an_unknown_primitive_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown primitive"):
        TrialOutcome("poke", 0.0, 0.0, 1.0, np.zeros(3), np.zeros(3), APPROACH)
