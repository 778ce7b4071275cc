"""The frozen teacher's feature cache (`pipeline.perception.distill.TeacherCache`), L_2D-3D computed from it against
the teacher run on the whole crop, and the class balance of the semantic losses (`class_balance`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from models.encoder2d import DomainAdaptor, Encoder2D, SemanticAdaptor
from pipeline.perception.class_balance import class_weights, floored_frequencies, start_from_prior
from pipeline.perception.distill import TeacherCache, distill_term, point_pixels, teacher_features
from pipeline.perception.losses import distill_loss
from pipeline.perception.view_data import GRID_2D, GRID_3D, View


def _view(key: int, n: int = 400, seed: int = 0) -> View:
    rng = np.random.default_rng(seed)
    grid3 = rng.integers(60, 160, (n, 2))
    grid2 = grid3 * GRID_2D // GRID_3D
    z = np.zeros((n, 3), np.float32)
    return View(key, z, z, np.zeros(n, np.int64), np.full(n, -1), z, np.zeros(0, np.int64), grid3, grid2,
                torch.from_numpy(rng.uniform(0, 1, (3, 224, 224)).astype(np.float32)))


@pytest.fixture(scope="module")
def teacher() -> Encoder2D:
    torch.manual_seed(0)
    return Encoder2D(width=8).eval()


def test_cache_computes_once_and_holds_the_teachers_features_at_the_point_pixels(teacher: Encoder2D) -> None:
    views = [_view(0, seed=1), _view(1, seed=2)]
    cache = TeacherCache(teacher, max_bytes=1 << 30)
    full = teacher_features(teacher, torch.stack([v.crop for v in views]))  # batched, the whole map
    for v in views:
        got = cache.features(v, 0)
        want = full[v.key].flatten(1)[:, torch.from_numpy(point_pixels(v))].T
        assert got.dtype == torch.float16 and got.shape == (len(point_pixels(v)), 512)
        torch.testing.assert_close(got.float(), want, atol=2e-3, rtol=2e-3)
    assert cache.computed == 2
    crop_less = View(*[getattr(views[0], f) for f in View.__dataclass_fields__ if f != "crop"], None)
    again = cache.features(crop_less, 0)  # kept: the crop is not needed, the teacher does not run
    assert cache.computed == 2 and again is cache.features(views[0], 0)
    assert not cache.has(0, 1)
    with pytest.raises(ValueError, match="no crop"):
        cache.features(crop_less, 1)


def test_a_full_cache_recomputes_the_same_values(teacher: Encoder2D) -> None:
    v = _view(3, seed=4)
    small = TeacherCache(teacher, max_bytes=1000)  # holds nothing
    first, second = small.features(v, 0), small.features(v, 0)
    assert small.computed == 2 and small.bytes == 0 and not small.has(3, 0)
    assert torch.equal(first, second)
    assert torch.equal(first, TeacherCache(teacher, 1 << 30).features(v, 0))


def test_distill_term_from_cached_features_equals_the_on_the_fly_formula(teacher: Encoder2D) -> None:
    """The loss from cached features equals the teacher run on the whole crop, through the domain adaptor as a
    1x1 convolution, with the same pixels drawn (to the cache's float16 rounding)."""
    torch.manual_seed(1)
    views = [_view(0, seed=5), _view(1, seed=6)]
    domain, semantic = DomainAdaptor(512, 16), SemanticAdaptor(16)
    f = torch.randn(sum(len(v.grid3) for v in views), 16)
    batch = torch.cat([torch.full((len(v.grid3),), b) for b, v in enumerate(views)])
    cache = TeacherCache(teacher, 1 << 30)
    got = distill_term(f, batch, views, [cache.features(v, 0) for v in views], domain, semantic, 50,
                       torch.Generator().manual_seed(7))
    # the reference: whole maps, adaptor as a convolution, distill_loss drawing the pixels itself
    from pipeline.perception.voxels import scatter_to_grid

    g = torch.Generator().manual_seed(7)
    f3_map = semantic(torch.stack([scatter_to_grid(f[batch == b], torch.from_numpy(v.grid3), GRID_3D)[0]
                                   for b, v in enumerate(views)]))
    f2_map = domain(teacher_features(teacher, torch.stack([v.crop for v in views])).half().float())
    # each view's InfoNCE in units of its chance level, ln P (P = 50 pixels drawn)
    ref = torch.stack([distill_loss(f3_map[b].flatten(1)[:, torch.from_numpy(point_pixels(v))].T,
                                    f2_map[b].flatten(1)[:, torch.from_numpy(point_pixels(v))].T, max_pixels=50,
                                    generator=g) / math.log(50) for b, v in enumerate(views)]).mean()
    torch.testing.assert_close(got, ref, atol=2e-3, rtol=2e-3)
    with pytest.raises(ValueError, match="teacher feature sets"):
        distill_term(f, batch, views, [cache.features(views[0], 0)], domain, semantic, 50, g)


def test_class_weights_and_prior_on_hand_made_counts() -> None:
    prior = floored_frequencies(np.array([90.0, 10.0, 0.0]))
    assert prior[2] > 0 and np.isclose(prior.sum(), 1.0)
    w = class_weights(np.array([0.9, 0.1]), 0.5)
    # (1/0.9)^0.5 : (1/0.1)^0.5 = 1 : 3, scaled so that 0.9 w0 + 0.1 w1 = 1
    np.testing.assert_allclose(w, np.array([1.0, 3.0]) / (0.9 + 0.3))
    np.testing.assert_allclose(class_weights(np.array([0.9, 0.1]), 0.0), [1.0, 1.0])
    bias = torch.zeros(2)
    start_from_prior(bias, np.array([0.9, 0.1]) * w)
    p = torch.softmax(bias, 0).numpy()
    np.testing.assert_allclose(p, np.array([0.9, 0.3]) / 1.2, rtol=1e-6)
