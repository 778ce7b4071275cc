"""Voxels and the distillation pixel grid against per-point loops; the NPCS loss at its target and under each
class's symmetry group; the distillation loss prefers discriminative over constant (collapsed) features; the
semantic Dice loss against a per-class loop, and in the sem term at the profile's weight."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from pipeline.assets.taxonomy import symmetry_group
from pipeline.perception.losses import dice_loss, distill_loss, npcs_loss, npcs_point_loss
from pipeline.perception.voxels import crop_pixels, devoxelize, grid_size, scatter_to_grid, voxelize


def test_grid_is_padded_for_every_level() -> None:
    assert grid_size(0.02, 7) == 128 and grid_size(0.01, 7) == 256 and grid_size(0.02, 1) == 100


def test_voxelize_round_trip_equals_per_point_loop() -> None:
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(5000, 3, generator=g, dtype=torch.float64) * 2 - 1
    xyz = xyz / xyz.norm(dim=1, keepdim=True).clamp_min(1.0)
    feats = torch.randn(5000, 4, generator=g, dtype=torch.float64)
    batch = torch.randint(0, 2, (5000,), generator=g)
    idx, vfeat, inverse = voxelize(xyz, feats, 0.1, batch)
    assert idx.dtype == torch.int32 and idx.is_contiguous() and len(idx) == len(vfeat)
    back = devoxelize(vfeat, inverse)
    cells = np.floor((xyz.numpy() + 1.0) / 0.1).astype(int)
    for i in range(0, 5000, 97):  # the slow reference: the mean over the points that share the cell and batch
        same = (cells == cells[i]).all(1) & (batch.numpy() == int(batch[i]))
        np.testing.assert_allclose(back[i].numpy(), feats.numpy()[same].mean(0), rtol=1e-12)
        assert idx[inverse[i]].tolist() == [int(batch[i]), *cells[i].tolist()]
    const = vfeat[inverse]  # features constant within a voxel come back (to the rounding of their mean)
    np.testing.assert_allclose(devoxelize(voxelize(xyz, const, 0.1, batch)[1], inverse).numpy(), const.numpy(),
                               rtol=1e-14, atol=1e-16)
    with pytest.raises(ValueError):
        voxelize(xyz * 2, feats, 0.1)


def test_each_point_lands_on_its_own_pixel_of_the_crop() -> None:
    g = torch.Generator().manual_seed(1)
    pixel = torch.randint(100, 548, (3000, 2), generator=g)
    grid_px = crop_pixels(pixel, 100, 100, 448, 223)
    feats = torch.randn(3000, 5, generator=g, dtype=torch.float64)
    grid, mask = scatter_to_grid(feats, grid_px, 223)
    assert grid.shape == (5, 223, 223) and int(mask.sum()) == len(torch.unique(grid_px, dim=0))
    for i in range(0, 3000, 31):  # per-point loop: the mean of the points on that pixel
        r, c = grid_px[i].tolist()
        assert r == int((pixel[i, 0] - 100 + 0.5) * 223 / 448) and c == int((pixel[i, 1] - 100 + 0.5) * 223 / 448)
        same = (grid_px == grid_px[i]).all(1)
        np.testing.assert_allclose(grid[:, r, c].numpy(), feats[same].mean(0).numpy(), rtol=1e-12)
    assert float(grid[:, ~mask].abs().sum()) == 0.0
    with pytest.raises(ValueError, match="outside the crop"):
        crop_pixels(torch.tensor([[99, 200]]), 100, 100, 448)


def _instances(seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    target = torch.rand(900, 3, generator=g, dtype=torch.float64) - 0.5
    instance = torch.arange(900) // 100 - 1  # -1: no part, then instances 0..7
    classes = torch.tensor([1, 2, 3, 4, 6, 7, 8, 9])
    return target, instance, classes


def test_npcs_loss_is_zero_at_the_target_and_under_every_symmetry() -> None:
    target, instance, classes = _instances(0)
    assert float(npcs_loss(target.clone(), target, instance, classes)) == 0.0
    assert float(npcs_point_loss(torch.tensor(0.01))) == pytest.approx(0.05)  # the two branches meet
    for i, c in enumerate(classes.tolist()):
        for R in symmetry_group(c):
            pred = target.clone()
            m = instance == i
            pred[m] = target[m] @ torch.from_numpy(R).T
            assert float(npcs_loss(pred, target, instance, classes)) < 1e-12, (c, R)
    # a rotation outside the group costs
    pred = target.clone()
    R = torch.from_numpy(Rotation.from_euler("x", 40, degrees=True).as_matrix())
    pred[instance >= 0] = target[instance >= 0] @ R.T
    assert float(npcs_loss(pred, target, instance, classes)) > 0.01
    drawer = torch.tensor([5] * 8)  # no symmetry: a 180-degree turn about z is wrong for a drawer
    flipped = target @ torch.from_numpy(symmetry_group(1)[1]).T
    assert float(npcs_loss(flipped, target, instance, drawer)) > 0.01


def test_distillation_prefers_discriminative_over_constant_features() -> None:
    g = torch.Generator().manual_seed(2)
    f2 = torch.randn(1500, 16, generator=g)
    discriminative = f2 + 0.1 * torch.randn(1500, 16, generator=g)
    constant = torch.ones(1500, 16)
    lc = float(distill_loss(constant, f2, max_pixels=1024, generator=torch.Generator().manual_seed(0)))
    ld = float(distill_loss(discriminative, f2, max_pixels=1024, generator=torch.Generator().manual_seed(0)))
    assert lc >= np.log(1024) - 1e-4, "a collapsed 3D feature scores at least log(P) (Jensen)"
    assert ld < 0.5 * np.log(1024)
    collapsed_2d = float(distill_loss(discriminative, torch.ones(1500, 16), max_pixels=1024))
    assert collapsed_2d == pytest.approx(np.log(1024), rel=1e-5), "nor does collapsing the 2D adaptor"
    both_collapsed = float(distill_loss(constant, torch.ones(1500, 16), max_pixels=1024))
    assert both_collapsed == pytest.approx(np.log(1024), rel=1e-5), "collapsing both adaptors does not help"


def _dice_reference(logits: np.ndarray, labels: np.ndarray) -> float:
    """The slow reference: per class present in `labels`, 1 - 2 * sum p * [y = c] / (sum p + count), by loops."""
    e = np.exp(logits - logits.max(1, keepdims=True))
    p = e / e.sum(1, keepdims=True)
    losses = []
    for c in range(logits.shape[1]):
        count = sum(1 for y in labels if y == c)
        if count == 0:
            continue
        inter = sum(p[i, c] for i in range(len(labels)) if labels[i] == c)
        losses.append(1 - 2 * inter / (p[:, c].sum() + count))
    return float(np.mean(losses))


def test_dice_loss_matches_a_per_class_loop_and_leaves_out_absent_classes() -> None:
    """Random logits over 10 classes, labels holding 6 of them (one class with a single point): the loss equals the
    loop; a perfect prediction scores ~0 and ignores the absent classes' columns. Catches: averaging over all 10
    classes (an absent class adds 1 each), a batch-wide (not per-class) Dice, probabilities not summing per point."""
    rng = np.random.default_rng(3)
    logits = rng.normal(0, 2, (400, 10))
    labels = rng.choice([0, 0, 0, 1, 4, 5, 7], 400)
    labels[17] = 9
    got = float(dice_loss(torch.from_numpy(logits), torch.from_numpy(labels)))
    assert got == pytest.approx(_dice_reference(logits, labels), rel=1e-9)
    perfect = np.full((400, 10), -30.0)
    perfect[np.arange(400), labels] = 30.0
    assert float(dice_loss(torch.from_numpy(perfect), torch.from_numpy(labels))) < 1e-9
    with pytest.raises(ValueError, match="labels"):
        dice_loss(torch.from_numpy(logits), torch.from_numpy(labels[:10]))


def test_the_sem_term_adds_the_dice_loss_at_the_profile_weight(monkeypatch: pytest.MonkeyPatch) -> None:
    """`output_losses` at dice weight 0.5: the sem term is the weighted cross-entropy plus half the Dice loss; and
    `TrainPerception.config` carries the profile's `sem_dice_weight` (0 on every profile: tried on `quick`'s
    validation views and not kept, docs/conventions.md §10). Catches: the weight not reaching the loss, the Dice term
    dropped, the profile field not passed on."""
    from pipeline.perception.batch_losses import output_losses
    from pipeline.perception.forward import Batch, Outputs
    from schemas.profile import PROFILES, get_profile
    from tasks.train_perception import TrainPerception

    g = torch.Generator().manual_seed(1)
    n = 300
    logits = torch.randn(n, 10, generator=g, dtype=torch.float64)
    sem = torch.randint(0, 10, (n,), generator=g)
    xyz = torch.rand(n, 3, generator=g, dtype=torch.float64)
    x = Batch(xyz, xyz, torch.zeros(n, dtype=torch.int64), sem, torch.full((n,), -1), xyz, torch.zeros(0))
    out = Outputs(torch.zeros(n, 4, dtype=torch.float64), logits, torch.zeros(n, 3, dtype=torch.float64),
                  torch.zeros(n), torch.zeros(n, dtype=torch.int64))
    w = torch.linspace(0.5, 2.0, 10, dtype=torch.float64)
    ce = torch.nn.functional.cross_entropy(logits, sem, weight=w)
    assert float(output_losses(out, x, w)["sem"]) == pytest.approx(float(ce), rel=1e-12)
    assert float(output_losses(out, x, w, 0.5)["sem"]) == pytest.approx(float(ce + 0.5 * dice_loss(logits, sem)),
                                                                        rel=1e-12)
    quick = get_profile("quick")
    assert quick.sem_dice_weight == 0.0 and TrainPerception(profile="quick").config().sem_dice_weight == 0.0
    assert "sem_dice_weight" in TrainPerception.PROFILE_FIELDS  # a profile that sets it trains (and caches) apart
    monkeypatch.setitem(PROFILES, "probe", quick.model_copy(update={"name": "probe", "sem_dice_weight": 0.5}))
    assert TrainPerception(profile="probe").config().sem_dice_weight == 0.5
