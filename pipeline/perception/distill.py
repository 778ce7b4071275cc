"""L_2D-3D of a batch (docs/conventions.md §10): each view's 3D point features are laid on the 223x223 pixel grid of
its crop (`scatter_to_grid`), brought to 112x112 by the semantic adaptor, and compared (InfoNCE, `distill_loss`)
with the frozen teacher's 512-d features of the same crop through the domain adaptor, at the 112x112 pixels that
hold points (at most `max_pixels` a view, drawn by a seeded generator)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from models.encoder2d import DomainAdaptor, Encoder2D, SemanticAdaptor
from pipeline.perception.losses import distill_loss
from pipeline.perception.view_data import GRID_2D, GRID_3D, View
from pipeline.perception.voxels import scatter_to_grid


def teacher_features(teacher: Encoder2D, crops: torch.Tensor) -> torch.Tensor:
    """(B,3,224,224) crops -> (B,512,112,112) features of the frozen teacher (eval mode, no gradient)."""
    teacher.eval()
    with torch.no_grad():
        features, _ = teacher(crops)
    return features


def distill_term(f: torch.Tensor, batch: torch.Tensor, views: Sequence[View], teacher: Encoder2D,
                 domain: DomainAdaptor, semantic: SemanticAdaptor, max_pixels: int, generator: torch.Generator
                 ) -> torch.Tensor:
    """Mean over the batch's views of L_2D-3D. f (N,z) point features of the batch, batch (N,) view index, views
    the batch's views (with crops, `ViewReader.view(..., with_crop=True)`)."""
    if any(v.crop is None for v in views):
        raise ValueError("distillation needs each view's crop (read the views with with_crop=True)")
    device = f.device
    grids = []
    for b, v in enumerate(views):
        grid, _ = scatter_to_grid(f[batch == b], torch.from_numpy(v.grid3).to(device), GRID_3D)
        grids.append(grid)
    f3_map = semantic(torch.stack(grids))  # (B,z,112,112)
    crops = torch.stack([v.crop for v in views if v.crop is not None]).to(device)
    f2_map = domain(teacher_features(teacher, crops))  # (B,z,112,112)
    losses = []
    for b, v in enumerate(views):
        flat = np.unique(v.grid2[:, 0] * GRID_2D + v.grid2[:, 1])
        idx = torch.from_numpy(flat).to(device)
        f3 = f3_map[b].flatten(1)[:, idx].T
        f2 = f2_map[b].flatten(1)[:, idx].T
        losses.append(distill_loss(f3, f2, max_pixels=max_pixels, generator=generator))
    return torch.stack(losses).mean()
