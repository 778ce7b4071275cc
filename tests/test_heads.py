"""Proposal voxels (and their position channels) against a per-proposal loop, ScoreNet's max-pool against a
loop, the NPCS head's class channels, and the offset / ScoreNet loss targets on hand-made values."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from models.heads import NPCSHead, PointHeads, ScoreNet
from pipeline.perception.losses import offset_loss, soft_iou_target
from pipeline.perception.voxels import proposal_voxels


def _cloud(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    xyz = torch.rand(900, 3, generator=g) * 1.6 - 0.8
    feats = torch.randn(900, 16, generator=g)
    proposals = [torch.arange(0, 300), torch.arange(250, 600), torch.arange(700, 900)]
    return xyz, feats, proposals


def test_proposal_voxels_equal_a_loop_over_proposals() -> None:
    xyz, feats, proposals = _cloud()
    idx, vf, inverse, point_index = proposal_voxels(xyz, feats, proposals, 50)
    assert torch.equal(point_index, torch.cat(proposals)) and idx.dtype == torch.int32
    start = 0
    for k, p in enumerate(proposals):
        q = xyz[p].double()
        cells = torch.floor((q - q.min(0).values) / (q.max(0).values - q.min(0).values).max() * 50).clamp(0, 49)
        for j in range(0, len(p), 37):
            v = inverse[start + j]
            assert idx[v].tolist() == [k, *cells[j].long().tolist()]
            same = (cells == cells[j]).all(1)
            np.testing.assert_allclose(vf[v].numpy(), feats[p][same].mean(0).numpy(), rtol=1e-5, atol=1e-6)
        start += len(p)
    assert idx[:, 1:].max() <= 49 and idx[:, 1:].min() >= 0


def test_proposal_voxels_add_each_points_position_in_its_proposals_box() -> None:
    """With `positions`, three channels after the features: the mean over a voxel's points of (p - box centre) /
    the box's longest side, per proposal (a point in two proposals has a position in each). Catches: positions
    in the unit ball instead of the proposal's box, or one proposal's box used for another's."""
    xyz, feats, proposals = _cloud()
    idx, vf, inverse, _ = proposal_voxels(xyz, feats, proposals, 50)
    idx_p, vf_p, inverse_p, _ = proposal_voxels(xyz, feats, proposals, 50, positions=True)
    assert torch.equal(idx, idx_p) and torch.equal(inverse, inverse_p) and vf_p.shape == (len(vf), 19)
    torch.testing.assert_close(vf_p[:, :16], vf)
    start = 0
    for p in proposals:
        q = xyz[p].double()
        lo, hi = q.min(0).values, q.max(0).values
        pos = (q - (lo + hi) / 2) / (hi - lo).max()
        for j in range(0, len(p), 41):
            v = inverse_p[start + j]
            same = inverse_p[start:start + len(p)] == v
            np.testing.assert_allclose(vf_p[v, 16:].numpy(), pos[same].mean(0).numpy(), rtol=1e-5, atol=1e-6)
        start += len(p)
    assert float(vf_p[:, 16:].abs().max()) <= 0.5 + 1e-6


def test_scorenet_pools_the_max_of_each_proposal_and_npcs_channels() -> None:
    torch.manual_seed(0)
    xyz, feats, proposals = _cloud(1)
    idx, vf_p, inverse, _ = proposal_voxels(xyz, feats, proposals, 50, positions=True)
    vf = vf_p[:, :16]
    net = ScoreNet(16).eval()
    f = net.unet(idx, vf, len(proposals), 50)
    for k in range(len(proposals)):  # the max-pool, by a loop
        np.testing.assert_allclose(net.score(f[idx[:, 0] == k].max(0).values[None]).item(),
                                   net(idx, vf, len(proposals))[k].item(), rtol=1e-5, atol=1e-6)
    npcs = NPCSHead(16).eval()(idx, vf_p, len(proposals), inverse)
    assert npcs.shape == (len(inverse), 9, 3)
    cls = torch.randint(1, 10, (len(inverse),))
    sel = NPCSHead.select(npcs, cls)
    assert torch.equal(sel[5], npcs[5, cls[5] - 1])
    sem, off = PointHeads(16).eval()(feats)
    assert sem.shape == (900, 10) and off.shape == (900, 3)


def test_offset_and_score_targets() -> None:
    target = torch.tensor([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 1.0]])
    instance = torch.tensor([0, 0, -100])
    l1, direction = offset_loss(target.clone(), target, instance)
    assert float(l1) == 0.0 and float(direction) == pytest.approx(-1.0)
    l1, direction = offset_loss(-target, target, instance)
    assert float(l1) == pytest.approx((2 + 4) / 2) and float(direction) == pytest.approx(1.0)
    none = offset_loss(target, target, torch.full((3,), -100))
    assert float(none[0]) == 0.0 and float(none[1]) == 0.0
    np.testing.assert_allclose(soft_iou_target(torch.tensor([0.1, 0.25, 0.5, 0.75, 0.9])).numpy(),
                               [0, 0, 0.5, 1, 1])
