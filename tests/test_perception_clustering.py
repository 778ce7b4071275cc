"""Dual-set clustering against a plain BFS reference on random clouds, and NMS on hand-made proposals."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.perception.clustering import (
    ball_components,
    ball_components_reference,
    dual_set_proposals,
    mask_iou,
    nms,
)


@pytest.mark.parametrize("seed", range(6))
def test_ball_components_equal_bfs_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(200, 1500))
    centres = rng.uniform(-0.8, 0.8, (8, 3))
    pts = centres[rng.integers(8, size=n)] + rng.normal(scale=rng.uniform(0.005, 0.03), size=(n, 3))
    labels = rng.integers(0, 4, n)
    radius, k = float(rng.uniform(0.01, 0.05)), int(rng.integers(1, 8))
    fast, ref = ball_components(pts, labels, radius, k), ball_components_reference(pts, labels, radius, k)
    assert len(fast) == len(ref) and len(fast) > 0
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_array_equal(a, b)
        assert len(np.unique(labels[a])) == 1 and labels[a[0]] != 0, "one predicted class, never 'others'"


def test_hand_made_clusters_and_the_offset_set() -> None:
    line = np.stack([np.arange(6) * 0.02, np.zeros(6), np.zeros(6)], 1)  # 6 points 0.02 apart: one chain
    far = line + [1.0, 0, 0]
    pts = np.concatenate([line, far, [[0.5, 0.5, 0.5]]])
    labels = np.array([1] * 6 + [2] * 3 + [1] * 3 + [3])
    comps = ball_components(pts, labels, 0.03, 1)
    assert [c.tolist() for c in comps] == [[0, 1, 2, 3, 4, 5], [6, 7, 8], [9, 10, 11], [12]]
    assert [c.tolist() for c in ball_components(pts, labels, 0.03, 5)] == [[0, 1, 2, 3, 4, 5]]
    # offsets that pull two far points onto one centre join them in the shifted set only
    two = np.array([[0.0, 0, 0], [0.5, 0, 0]] * 3)
    offsets = np.array([[0.25, 0, 0], [-0.25, 0, 0]] * 3)
    props = dual_set_proposals(two, offsets, np.ones(6, int), radius=0.03, min_points=5)
    assert [p.tolist() for p in props] == [[0, 1, 2, 3, 4, 5]]


def test_nms_on_hand_made_proposals() -> None:
    n = 10
    m = np.zeros((4, n), bool)
    m[0, :6] = True          # best score
    m[1, :5] = True          # IoU 5/6 with 0: suppressed
    m[2, 5:] = True          # IoU 1/10 with 0: kept
    m[3, 6:] = True          # IoU 4/5 with 2, 0 with 0: suppressed by 2
    np.testing.assert_allclose(mask_iou(m[:1], m[1:2]), [[5 / 6]])
    assert nms(m, np.array([0.9, 0.8, 0.7, 0.6]), 0.3).tolist() == [0, 2]
    assert nms(m, np.array([0.5, 0.8, 0.7, 0.6]), 0.3).tolist() == [1, 2], "order by score"
    assert nms(m, np.array([0.5, 0.5, 0.5, 0.5]), 0.3).tolist() == [0, 2], "ties: lower index first"
    assert nms(m, np.array([0.9, 0.8, 0.7, 0.6]), 0.9).tolist() == [0, 1, 2, 3], "nothing overlaps that much"
    with pytest.raises(ValueError):
        nms(m, np.array([0.9, 0.8]))
