"""Umeyama's similarity and RANSAC (`pipeline.geometry.umeyama`, `ransac_similarity`): dst ≈ s·R·src + t."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.geometry import ransac_similarity, umeyama


def _random_similarity(rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    return float(rng.uniform(0.05, 20.0)), Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 3, 3)


@pytest.mark.parametrize("seed", range(10))
def test_umeyama_recovers_random_similarities(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s, R, t = _random_similarity(rng)
    src = rng.uniform(-0.5, 0.5, (int(rng.integers(3, 200)), 3))
    dst = s * src @ R.T + t
    s2, R2, t2 = umeyama(src, dst)
    assert abs(s2 - s) < 1e-9 * s
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    assert np.isclose(np.linalg.det(R2), 1.0)


def test_umeyama_on_planar_points_stays_a_rotation() -> None:
    """A flat part (all NPCS z = 0): the reflection that fits equally well must not be returned."""
    rng = np.random.default_rng(1)
    s, R, t = _random_similarity(rng)
    src = np.c_[rng.uniform(-0.5, 0.5, (50, 2)), np.zeros(50)]
    s2, R2, t2 = umeyama(src, s * src @ R.T + t)
    np.testing.assert_allclose(R2, R, atol=1e-9)
    assert np.isclose(s2, s) and np.isclose(np.linalg.det(R2), 1.0)


def test_umeyama_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="coincide"):
        umeyama(np.ones((5, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="collinear"):
        line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
        umeyama(line, line)
    with pytest.raises(ValueError, match=r"\(N,3\)"):
        umeyama(np.zeros((5, 2)), np.zeros((5, 2)))


@pytest.mark.parametrize("seed", range(5))
def test_ransac_recovers_similarities_with_40_percent_gross_outliers(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    s, R, t = _random_similarity(rng)
    n = 300
    src = rng.uniform(-0.5, 0.5, (n, 3))
    dst = s * src @ R.T + t + rng.normal(0, 1e-4 * s, (n, 3))
    bad = rng.permutation(n)[: int(0.4 * n)]
    dst[bad] += rng.normal(0, 2 * s, (len(bad), 3))  # gross: about 2 object sizes off
    s2, R2, t2, inliers = ransac_similarity(src, dst, threshold=0.01 * s, iterations=200, seed=seed)
    truth = np.ones(n, bool)
    truth[bad] = False
    assert abs(s2 - s) < 1e-3 * s
    np.testing.assert_allclose(R2, R, atol=1e-3)
    np.testing.assert_allclose(t2, t, atol=1e-3 * s + 1e-6)
    assert np.array_equal(inliers, truth | (np.linalg.norm(dst - (s * src @ R.T + t), axis=1) < 0.01 * s))
    # plain least squares on the same points is far off: the outliers matter
    s3, R3, _ = umeyama(src, dst)
    assert abs(s3 - s) > 0.05 * s or np.abs(R3 - R).max() > 0.05


def test_ransac_is_deterministic_for_a_seed_and_checks_its_arguments() -> None:
    rng = np.random.default_rng(7)
    src = rng.uniform(-0.5, 0.5, (60, 3))
    dst = src * 2.0 + rng.normal(0, 0.3, (60, 3))
    a = ransac_similarity(src, dst, 0.5, 50, seed=3)
    b = ransac_similarity(src, dst, 0.5, 50, seed=3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    with pytest.raises(ValueError, match="threshold"):
        ransac_similarity(src, dst, 0.0)
    with pytest.raises(ValueError, match="3 inliers"):
        ransac_similarity(src, rng.normal(0, 10, (60, 3)), 1e-9, 20)


def test_batched_umeyama_and_ransac_equal_their_plain_references() -> None:
    from pipeline.geometry.similarity import ransac_similarity_reference, umeyama_batch

    rng = np.random.default_rng(11)
    src = rng.uniform(-0.5, 0.5, (50, 4, 3))
    src[3] = np.outer(np.arange(4.0), [1.0, 2.0, 3.0])  # collinear: invalid
    dst = src * 1.7 + rng.normal(0, 0.05, src.shape)
    s, R, t, valid = umeyama_batch(src, dst)
    assert not valid[3] and valid.sum() == 49
    for b in np.flatnonzero(valid):
        s1, R1, t1 = umeyama(src[b], dst[b])
        assert np.isclose(s[b], s1) and np.allclose(R[b], R1) and np.allclose(t[b], t1)
    for seed in range(4):
        sim = _random_similarity(rng)
        a = rng.uniform(-0.5, 0.5, (120 if seed % 2 else 40, 3))
        b = sim[0] * a @ sim[1].T + sim[2]
        b[: len(a) // 3] += rng.normal(0, sim[0], (len(a) // 3, 3))
        fast = ransac_similarity(a, b, 0.01 * sim[0], 60, seed)
        slow = ransac_similarity_reference(a, b, 0.01 * sim[0], 60, seed)
        assert np.array_equal(fast[3], slow[3])
        assert np.isclose(fast[0], slow[0]) and np.allclose(fast[1], slow[1]) and np.allclose(fast[2], slow[2])
