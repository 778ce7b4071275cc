"""The 7-level sparse UNet at the seed's voxel size on a partial view: the right shapes through every level (the
padded grid), gradients to every parameter, and a few optimisation steps that lower a segmentation loss."""

from __future__ import annotations

import pytest
import torch

from models.sparse_unet import SparseUNet
from models.spconv_cpu import sparse_tensor
from pipeline.perception.voxels import devoxelize, grid_size, voxelize


def _view(n: int = 3000, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A partial view of a box-and-slab object in the unit ball: xyz (N,3), rgb (N,3) in [0,1], labels (N,) 0/1."""
    g = torch.Generator().manual_seed(seed)
    face = torch.rand(n, 3, generator=g) * torch.tensor([1.2, 1.2, 0.0]) - torch.tensor([0.6, 0.6, 0.2])
    slab = face[: n // 3] * torch.tensor([0.3, 0.3, 1.0]) + torch.tensor([0.3, 0.3, 0.35])
    xyz = torch.cat([face[n // 3:], slab])
    labels = torch.cat([torch.zeros(n - n // 3, dtype=torch.int64), torch.ones(n // 3, dtype=torch.int64)])
    rgb = torch.rand(n, 3, generator=g)
    return xyz, rgb, labels


def test_seven_levels_at_voxel_002_and_training_steps() -> None:
    torch.manual_seed(0)
    xyz, rgb, labels = _view()
    idx, feats, inverse = voxelize(xyz, torch.cat([xyz, rgb], 1), 0.02)
    g = grid_size(0.02, 7)
    assert g == 128
    net = SparseUNet(in_channels=6, feature_dim=16, levels=7)
    head = torch.nn.Linear(16, 2)
    out = net(sparse_tensor(feats, idx, [g, g, g], 1))
    assert out.features.shape == (len(idx), 16)
    assert torch.equal(out.indices, idx), "the output lies on the input voxels"
    point_feats = devoxelize(out.features, inverse)
    assert point_feats.shape == (len(xyz), 16)
    opt = torch.optim.Adam([*net.parameters(), *head.parameters()], lr=1e-2)
    losses = []
    for _ in range(6):
        out = net(sparse_tensor(feats, idx, [g, g, g], 1))
        loss = torch.nn.functional.cross_entropy(head(devoxelize(out.features, inverse)), labels)
        opt.zero_grad()
        loss.backward()
        assert all(p.grad is not None for p in net.parameters()), "every level is reached"
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.7 * losses[0], losses


def test_feature_dim_scales_the_channels() -> None:
    net = SparseUNet(feature_dim=32, levels=3)
    xyz, rgb, _ = _view(800, 1)
    idx, feats, _ = voxelize(xyz, torch.cat([xyz, rgb], 1), 0.02)
    g = grid_size(0.02, 3)
    assert net(sparse_tensor(feats, idx, [g, g, g], 1)).features.shape == (len(idx), 32)
    assert net.unet.inner is not None and net.unet.inner.down_blocks[0].body[2].out_channels == 64


def test_unique_rows_equals_torch_unique_dim0() -> None:
    """The fast mixed-radix `unique_rows` against its slow reference, `torch.unique(dim=0)`: the same sorted rows
    and the same inverse, on voxel keys with duplicates, on a single row, and with a wide batch column."""
    from pipeline.perception.voxels import unique_rows

    g = torch.Generator().manual_seed(3)
    cases = [torch.randint(0, 9, (5000, 4), generator=g), torch.randint(0, 200, (3000, 4), generator=g),
             torch.tensor([[0, 5, 1, 2]]), torch.cat([torch.randint(0, 4, (100, 1), generator=g) * 10_000,
                                                      torch.randint(0, 3, (100, 3), generator=g)], 1)]
    for keys in cases:
        rows, inverse = unique_rows(keys)
        ref_rows, ref_inverse = torch.unique(keys, dim=0, return_inverse=True)
        assert torch.equal(rows, ref_rows) and torch.equal(inverse, ref_inverse)
    with pytest.raises(ValueError, match="non-negative"):
        unique_rows(torch.tensor([[0, -1]]))
