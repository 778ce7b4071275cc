"""The rules behind the reported figures, each on hand-made values and named by the mutation it catches: the AP's
precision envelope, RANSAC's tie-break, pose accuracy's failed fits, the bootstrap's unit (whole objects), and
the optimised loss (task terms + w · distillation)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.evaluation.instance_ap import average_precision
from pipeline.evaluation.split_metrics import bootstrap_interval, pose_accuracy
from pipeline.geometry.similarity import best_hypothesis
from pipeline.perception.perception_training import TASK_TERMS, total_loss


def test_ap_uses_the_precision_envelope() -> None:
    """A false positive ranked above two true positives: precision 0, 1/2, 2/3 at recall 0, 1/2, 1; the envelope
    raises the first half to 2/3, so AP = 2/3 (without it, 0.583). Catches: the raw precision summed."""
    ap = average_precision(np.array([0.9, 0.8, 0.7]), np.array([False, True, True]), 2)
    assert ap == pytest.approx(2 / 3)


def test_ransac_breaks_ties_towards_the_smaller_residual() -> None:
    """Catches: ties broken by order alone (hypothesis 1), or fewer inliers preferred."""
    count, spent = np.array([5, 7, 7, 7]), np.array([0.01, 0.5, 0.2, 0.2])
    assert best_hypothesis(count, spent) == 2
    assert best_hypothesis(np.array([3, 4]), np.array([0.0, 9.0])) == 1


def test_pose_accuracy_counts_failed_fits_as_misses() -> None:
    """Catches: NaN errors (a failed fit) dropped from the denominator."""
    rot, trans = np.array([np.nan, 3.0, 4.0, 20.0]), np.array([1.0, np.nan, 2.0, 1.0])
    assert pose_accuracy(rot, trans, 5.0, 5.0) == pytest.approx(0.25)
    assert np.isnan(pose_accuracy(np.zeros(0), np.zeros(0), 5.0, 5.0))


def test_bootstrap_draws_whole_objects() -> None:
    """Object 0 has views 0-2, object 1 view 3: every resample holds views 0, 1 and 2 equally often. Catches:
    views resampled one by one."""
    drawn: list[np.ndarray] = []

    def statistic(idx: np.ndarray) -> list[float]:
        drawn.append(np.bincount(idx, minlength=4))
        return [float(np.mean(idx))]

    ci = bootstrap_interval(np.array([0, 0, 0, 1]), statistic, 200, seed=0)
    counts = np.stack(drawn[1:]) if len(drawn) > 200 else np.stack(drawn)
    assert np.all(counts[:, 0] == counts[:, 1]) and np.all(counts[:, 1] == counts[:, 2])
    assert set(counts[:, 3].tolist()) == {0, 1, 2} == set(counts[:, 0].tolist())
    assert ci.shape == (1, 2) and ci[0, 0] <= ci[0, 1]


def test_the_optimised_loss_is_task_terms_plus_weighted_distillation() -> None:
    """At w = 0.5. Catches: the distillation weight dropped (or applied to the task terms)."""
    terms = {t: torch.tensor(float(k + 1)) for k, t in enumerate(TASK_TERMS)}
    task = float(sum(terms.values()))
    assert float(total_loss(terms, 0.5)) == pytest.approx(task)
    assert float(total_loss({**terms, "distill": torch.tensor(3.0)}, 0.5)) == pytest.approx(task + 1.5)
    assert float(total_loss({**terms, "distill": torch.tensor(3.0)}, 0.0)) == pytest.approx(task)
