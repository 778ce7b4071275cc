"""The assembled 3D part perception network: sparse UNet, point heads, ScoreNet and the NPCS head (the GAPartNet
baseline; distillation adds its adaptors beside it). Modules only: the losses of a batch, with the clustering that
makes the proposals, are `pipeline.perception.batch_losses`."""

from __future__ import annotations

import torch
from torch import nn

from models.heads import NPCSHead, PointHeads, ScoreNet
from models.sparse_unet import SparseUNet
from models.spconv_cpu import sparse_tensor


class PerceptionNet(nn.Module):
    """xyz + rgb voxels -> per-voxel features (`voxel_features`), and the heads that read them."""

    def __init__(self, feature_dim: int = 16, levels: int = 7) -> None:
        super().__init__()
        self.feature_dim, self.levels = feature_dim, levels
        self.backbone = SparseUNet(6, feature_dim, levels)
        self.heads = PointHeads(feature_dim)
        self.scorenet = ScoreNet(feature_dim)
        self.npcs = NPCSHead(feature_dim)

    def voxel_features(self, indices: torch.Tensor, features: torch.Tensor, grid: int, batch_size: int
                       ) -> torch.Tensor:
        """(M,z) features of voxels at indices (M,4) with (M,6) xyz+rgb features on a `grid`^3 grid."""
        out: torch.Tensor = self.backbone(sparse_tensor(features, indices, [grid] * 3, batch_size)).features
        return out
