"""The 3D backbone: a PointGroup-style sparse UNet on spconv (docs/conventions.md §10).

Input: voxels of the unit-ball cloud (`pipeline.perception.voxels.voxelize`, voxel 0.02 by default, grid padded to a
multiple of 2^(levels-1)) with xyz + rgb features (6). Levels: channels z·[1, 2, ..., levels] (z = 16 gives the
seed's [16, 32, 48, 64, 80, 96, 112]), two residual submanifold blocks per level on the way down and two after the
skip concatenation on the way up, stride-2 sparse convolutions between levels and their inverses. Output: z
features per voxel (after BatchNorm + ReLU).
"""

from __future__ import annotations

import torch
from torch import nn

from models.spconv_cpu import spconv


class ResidualBlock(spconv.SparseModule):
    """Two 3x3x3 submanifold convolutions with batch norm, plus the input (projected by a linear map when the
    channel count changes)."""

    def __init__(self, c_in: int, c_out: int, key: str) -> None:
        super().__init__()
        self.skip = (spconv.SparseSequential(nn.Identity()) if c_in == c_out else
                     spconv.SparseSequential(spconv.SubMConv3d(c_in, c_out, 1, bias=False)))
        self.body = spconv.SparseSequential(
            nn.BatchNorm1d(c_in), nn.ReLU(), spconv.SubMConv3d(c_in, c_out, 3, padding=1, bias=False, indice_key=key),
            nn.BatchNorm1d(c_out), nn.ReLU(), spconv.SubMConv3d(c_out, c_out, 3, padding=1, bias=False,
                                                                indice_key=key))

    def forward(self, x: spconv.SparseConvTensor) -> spconv.SparseConvTensor:
        out = self.body(x)
        return out.replace_feature(out.features + self.skip(x).features)


class UBlock(nn.Module):
    """One level of the UNet and, recursively, the levels below it."""

    def __init__(self, channels: list[int], blocks: int = 2, level: int = 1) -> None:
        super().__init__()
        c = channels[0]
        self.down_blocks = spconv.SparseSequential(*[ResidualBlock(c, c, f"subm{level}") for _ in range(blocks)])
        self.inner: UBlock | None = None
        if len(channels) > 1:
            c2 = channels[1]
            self.down = spconv.SparseSequential(nn.BatchNorm1d(c), nn.ReLU(), spconv.SparseConv3d(
                c, c2, 2, stride=2, bias=False, indice_key=f"spconv{level + 1}"))
            self.inner = UBlock(channels[1:], blocks, level + 1)
            self.up = spconv.SparseSequential(nn.BatchNorm1d(c2), nn.ReLU(), spconv.SparseInverseConv3d(
                c2, c, 2, bias=False, indice_key=f"spconv{level + 1}"))
            self.up_blocks = spconv.SparseSequential(
                ResidualBlock(2 * c, c, f"subm{level}"), *[ResidualBlock(c, c, f"subm{level}")
                                                          for _ in range(blocks - 1)])

    def forward(self, x: spconv.SparseConvTensor) -> spconv.SparseConvTensor:
        x = self.down_blocks(x)
        if self.inner is None:
            return x
        y = self.up(self.inner(self.down(x)))
        return self.up_blocks(y.replace_feature(torch.cat([x.features, y.features], 1)))


class SparseUNet(nn.Module):
    """Voxel features (M, in_channels) at indices (M,4) -> (M, z) features."""

    def __init__(self, in_channels: int = 6, feature_dim: int = 16, levels: int = 7, blocks: int = 2) -> None:
        super().__init__()
        self.feature_dim, self.levels = feature_dim, levels
        channels = [feature_dim * (k + 1) for k in range(levels)]
        self.stem = spconv.SparseSequential(spconv.SubMConv3d(in_channels, channels[0], 3, padding=1, bias=False,
                                                              indice_key="subm1"))
        self.unet = UBlock(channels, blocks)
        self.out = spconv.SparseSequential(nn.BatchNorm1d(channels[0]), nn.ReLU())

    def forward(self, x: spconv.SparseConvTensor) -> spconv.SparseConvTensor:
        out: spconv.SparseConvTensor = self.out(self.unet(self.stem(x)))
        return out
