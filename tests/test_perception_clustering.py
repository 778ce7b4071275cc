"""Dual-set clustering against a plain BFS reference on random clouds, and NMS on hand-made proposals."""

from __future__ import annotations

import numpy as np
import pytest

import pipeline.perception.clustering as clustering
from pipeline.perception.cell_components import NEAR, UNDECIDED, cell_components, occupancy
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


def _clumps_and_chains(seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Points of 4 labels: tight clumps (thousands of pairs), loose blobs, and two axis-aligned chains whose steps
    are 0.999 r (one component) and 1.001 r (all apart), with `radius`."""
    rng = np.random.default_rng(seed)
    radius = float(rng.uniform(0.02, 0.04))
    clumps = rng.uniform(-0.5, 0.5, (4, 3))[rng.integers(4, size=500)] + rng.normal(scale=0.3 * radius, size=(500, 3))
    blobs = rng.uniform(-0.5, 0.5, (6, 3))[rng.integers(6, size=300)] + rng.normal(scale=radius, size=(300, 3))
    step = np.arange(12)[:, None] * np.array([[1.0, 0, 0]]) + rng.uniform(-1, 1, 3)
    chains = np.concatenate([step * 0.999 * radius, step * 1.001 * radius + 1.5])
    pts = np.concatenate([clumps, blobs, chains])
    labels = np.concatenate([rng.integers(1, 3, 500), rng.integers(0, 4, 300), np.full(24, 3)])
    return pts, labels, radius


@pytest.mark.parametrize("seed", range(4))
def test_the_cells_and_the_kdtree_give_the_reference_components(seed: int) -> None:
    pts, labels, radius = _clumps_and_chains(seed)
    ref = ball_components_reference(pts, labels, radius, 1)
    assert [len(c) for c in ref if labels[c[0]] == 3].count(12) >= 1, "the 0.999 r chain is one component"
    for dense in (0.0, np.inf, clustering.DENSE_OCCUPANCY):  # cells always, the k-d tree always, the mix
        got = ball_components(pts, labels, radius, 1, dense_occupancy=dense)
        assert len(got) == len(ref)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == np.int64


def test_the_cell_offsets_split_into_linked_undecided_and_apart() -> None:
    side = 1 / (2 * np.sqrt(3))  # radius 1
    for o in NEAR:  # the farthest corners of two cells at a linked offset are within the radius
        assert np.linalg.norm((np.abs(o) + 1) * side) <= 1
    assert len(NEAR) == 16 and len(UNDECIDED) > 0, "32 linked offsets of the 5^3 neighbourhood, half of each pair"
    for o in UNDECIDED:  # both outcomes possible: nearest corners within, farthest beyond
        assert np.linalg.norm(np.maximum(np.abs(o) - 1, 0) * side) <= 1 < np.linalg.norm((np.abs(o) + 1) * side)
    # two points at the far corners of cells 2 and 1 apart, sqrt(14) sides: the offset must be tested, not linked
    a, b = np.array([0.001, 0.001, 0.001]) * side, np.array([2.999, 1.999, 0.999]) * side
    assert np.linalg.norm(b - a) > 1
    assert len(np.unique(cell_components(np.stack([a, b]), 1.0))) == 2
    # cells 4 apart (undecided), 3-4 points each, and the one pair within the radius is A's first and B's last
    x = np.array([0.28, 0.01, 0.02, 4 * side + 0.28, 4 * side + 0.27, 4 * side + 0.005, 0.0])
    pts = np.stack([x, np.full(7, 0.1), np.full(7, 0.1)], 1)
    pts[6] = 0.0
    near = np.linalg.norm(pts[:6, None] - pts[None, :6], axis=2) <= 1
    assert near[:3, 3:].sum() == 1 and near[0, 5]
    assert len(np.unique(cell_components(pts, 1.0))) == 1


def test_a_clump_is_linked_through_cells_without_a_pair_list(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    clump = rng.normal(scale=0.005, size=(3000, 3))  # some 4.5 million pairs within 0.03
    assert occupancy(clump, 0.03) >= clustering.DENSE_OCCUPANCY

    def no_tree(*_: object, **__: object) -> None:
        raise AssertionError("a dense label built a k-d tree")

    monkeypatch.setattr(clustering, "cKDTree", no_tree)
    comps = ball_components(clump, np.ones(3000, int), 0.03, 5)
    assert len(comps) >= 1 and sum(len(c) for c in comps) >= 2900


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
