"""Heads of the part perception network (docs/conventions.md §10): semantic and offset per point, ScoreNet and the
class-specific NPCS head per proposal. Proposals arrive as voxels on their own 50^3 grids
(`pipeline.perception.voxels.proposal_voxels`, one spconv batch entry per proposal)."""

from __future__ import annotations

import torch
from torch import nn

from models.sparse_unet import UBlock
from models.spconv_cpu import sparse_tensor, spconv

N_SEM, N_PART = 10, 9


def mlp(dims: list[int]) -> nn.Sequential:
    """Linear layers with BatchNorm + ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for a, b in zip(dims[:-2], dims[1:-1], strict=True):
        layers += [nn.Linear(a, b), nn.BatchNorm1d(b), nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(dims[-2], dims[-1]))


class PointHeads(nn.Module):
    """(N,z) point features -> semantic logits (N,10) (0 = others; foreground score 1 - p(others)) and offsets
    (N,3) towards the instance centre, unit-ball units.

    The buffer `log_class_weight` (10,) holds the log of the weights the semantic cross-entropy was trained with
    (0: plain). A loss weighted by w_c is minimised by p_w(c|x) ∝ w_c p(c|x), so `calibrated` (the logits minus
    log w) gives the probabilities of the unweighted data (logit adjustment), which the foreground rule reads."""

    log_class_weight: torch.Tensor

    def __init__(self, feature_dim: int = 16) -> None:
        super().__init__()
        self.semantic = nn.Linear(feature_dim, N_SEM)
        self.offset = mlp([feature_dim, feature_dim, 3])
        self.register_buffer("log_class_weight", torch.zeros(N_SEM))

    def forward(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.semantic(f), self.offset(f)

    def set_class_weight(self, weight: torch.Tensor | None) -> None:
        """Record the semantic loss's class weights (10,) (None: plain cross-entropy)."""
        with torch.no_grad():
            self.log_class_weight.copy_(torch.zeros(N_SEM) if weight is None else weight.detach().cpu().log())

    def calibrated(self, logits: torch.Tensor) -> torch.Tensor:
        """(N,10) logits of the unweighted class probabilities: `logits - log_class_weight`."""
        return logits - self.log_class_weight.to(logits.dtype)


class _ProposalUNet(nn.Module):
    """A 2-level UNet [16, 32] over the proposals' voxels; (M,z) -> (M,16)."""

    def __init__(self, feature_dim: int) -> None:
        super().__init__()
        self.stem = spconv.SparseSequential(spconv.SubMConv3d(feature_dim, 16, 3, padding=1, bias=False,
                                                              indice_key="p_subm1"))
        self.unet = UBlock([16, 32], blocks=2, level=101)  # its own indice keys
        self.out = spconv.SparseSequential(nn.BatchNorm1d(16), nn.ReLU())

    def forward(self, idx: torch.Tensor, feats: torch.Tensor, n: int, size: int) -> torch.Tensor:
        x = sparse_tensor(feats, idx, [size, size, size], n)
        features: torch.Tensor = self.out(self.unet(self.stem(x))).features
        return features


class ScoreNet(nn.Module):
    """Proposal voxels -> one score logit per proposal: the UNet, max-pool over each proposal's voxels, Linear."""

    def __init__(self, feature_dim: int = 16, size: int = 50) -> None:
        super().__init__()
        self.size = size
        self.unet = _ProposalUNet(feature_dim)
        self.score = nn.Linear(16, 1)

    def forward(self, idx: torch.Tensor, feats: torch.Tensor, n_proposals: int) -> torch.Tensor:
        f = self.unet(idx, feats, n_proposals, self.size)
        which = idx[:, 0].long()
        pooled = torch.full((n_proposals, f.shape[1]), -torch.inf, dtype=f.dtype, device=f.device)
        pooled = pooled.scatter_reduce(0, which[:, None].expand_as(f), f, reduce="amax", include_self=True)
        logits: torch.Tensor = self.score(pooled).squeeze(1)
        return logits


POSITION_CHANNELS = 3
"""the NPCS head's input after the point features: the position in the proposal's box
(`pipeline.perception.voxels.proposal_voxels` with `positions`)"""


class NPCSHead(nn.Module):
    """Proposal voxels -> per listed point NPCS for every part class (P,9,3): the UNet, back to the points, then 9
    class-specific 3-layer MLPs; `select` takes the channel of each point's (ground-truth or predicted) class.
    Its voxels hold the point features and then the `POSITION_CHANNELS` position channels."""

    def __init__(self, feature_dim: int = 16, size: int = 50) -> None:
        super().__init__()
        self.size = size
        self.unet = _ProposalUNet(feature_dim + POSITION_CHANNELS)
        self.mlps = nn.ModuleList([mlp([16, 16, 16, 3]) for _ in range(N_PART)])

    def forward(self, idx: torch.Tensor, feats: torch.Tensor, n_proposals: int, inverse: torch.Tensor
                ) -> torch.Tensor:
        f = self.unet(idx, feats, n_proposals, self.size)[inverse]
        return torch.stack([m(f) for m in self.mlps], 1)

    @staticmethod
    def select(npcs: torch.Tensor, part_class: torch.Tensor) -> torch.Tensor:
        """(P,9,3) and (P,) classes 1-9 -> (P,3)."""
        return npcs[torch.arange(len(npcs), device=npcs.device), part_class.long() - 1]
