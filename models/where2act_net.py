"""The Where2act-style network (docs/conventions.md §12): per-point features of an observed cloud from the project's
sparse UNet, and Where2act's three heads on a point's feature:

- the critic: (feature, approach, close) -> the logit that this action at this point succeeds;
- the actor: feature -> `proposals` candidate actions (approach, close), unit and orthogonal (Where2act samples
  them from a conditional VAE; here a fixed set of proposals per point, trained by the best of them, as
  multiple-choice learning does);
- actionability: feature -> the logit of the critic's mean success over the actor's proposals at that point.

Modules only: clouds are voxelised (unit-ball frame; xyz and the surface normal per voxel) and the losses computed in
`pipeline.interaction.where2act_training`.
"""

from __future__ import annotations

import torch
from torch import nn

from models.sparse_unet import SparseUNet
from models.spconv_cpu import sparse_tensor

ACTION_DIM = 6
"""approach (3) and closing direction (3)"""


def mlp(dims: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (no normalisation: a head may see one point, a batch one positive)."""
    layers: list[nn.Module] = []
    for a, b in zip(dims[:-2], dims[1:-1], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(dims[-2], dims[-1]))


def orthonormal(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(…,6) raw action outputs -> approach (…,3) unit and close (…,3) unit, orthogonal to it (Gram-Schmidt, as
    the 6D rotation representation does)."""
    a = nn.functional.normalize(raw[..., :3], dim=-1)
    c = raw[..., 3:] - (raw[..., 3:] * a).sum(-1, keepdim=True) * a
    return a, nn.functional.normalize(c, dim=-1)


class Where2actNet(nn.Module):
    """Sparse UNet over (xyz, normal) voxels and the critic, actor and actionability heads."""

    def __init__(self, feature_dim: int = 16, levels: int = 5, proposals: int = 8, hidden: int = 64) -> None:
        super().__init__()
        self.feature_dim, self.levels, self.n_proposals = feature_dim, levels, proposals
        self.backbone = SparseUNet(6, feature_dim, levels)
        self.critic = mlp([feature_dim + ACTION_DIM, hidden, hidden, 1])
        self.actor = mlp([feature_dim, hidden, hidden, proposals * ACTION_DIM])
        self.actionability = mlp([feature_dim, hidden, 1])

    def voxel_features(self, indices: torch.Tensor, features: torch.Tensor, grid: int, batch_size: int
                       ) -> torch.Tensor:
        """(M,z) features of voxels at indices (M,4) with (M,6) xyz + normal features on a `grid`^3 grid."""
        out: torch.Tensor = self.backbone(sparse_tensor(features, indices, [grid] * 3, batch_size)).features
        return out

    def critic_logit(self, f: torch.Tensor, approach: torch.Tensor, close: torch.Tensor) -> torch.Tensor:
        """(B,) logits of actions (approach (B,3), close (B,3)) at points with features f (B,z)."""
        return self.critic(torch.cat([f, approach, close], 1))[:, 0]

    def propose(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's proposals at points with features f (B,z): approach (B,K,3) and close (B,K,3)."""
        return orthonormal(self.actor(f).view(len(f), self.n_proposals, ACTION_DIM))

    def actionability_logit(self, f: torch.Tensor) -> torch.Tensor:
        """(B,) actionability logits of points with features f (B,z)."""
        return self.actionability(f)[:, 0]

    def proposal_scores(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The critic's success probability (B,K) of each proposal at each point, and the proposals."""
        a, c = self.propose(f)
        k = self.n_proposals
        fk = f[:, None].expand(-1, k, -1).reshape(-1, f.shape[1])
        p = torch.sigmoid(self.critic_logit(fk, a.reshape(-1, 3), c.reshape(-1, 3))).view(len(f), k)
        return p, a, c
