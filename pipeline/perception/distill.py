"""L_2D-3D of a batch (docs/conventions.md §10): each view's 3D point features are laid on the 223x223 pixel grid of
its crop (`scatter_to_grid`), brought to 112x112 by the semantic adaptor, and compared (InfoNCE, `distill_loss`)
with the frozen teacher's 512-d features of the same crop through the domain adaptor, at the 112x112 pixels that
hold points (at most `max_pixels` a view, drawn by a seeded generator). Each view's InfoNCE is divided by ln P (P
the pixels compared): the term is then 1 for features that tell no pixel from another, 0 for perfect ones, whatever
the pixel budget, so at the start it is of the order of the task terms (raw, it starts at ln 1024 = 6.9 on `quick`
and swamps them).

The teacher is frozen and its input (the unaugmented crop of a view in one colour source) is fixed, so its features
are a function of (view, source): `TeacherCache` computes them once, at the pixels that hold points, in float16,
one crop at a time (a value never depends on what it was batched with), and keeps them up to a byte budget; past
the budget it computes them again on every use, to the same values. Training thus costs one teacher pass per
(view, source) instead of one per view and epoch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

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


def point_pixels(view: View) -> np.ndarray:
    """(P,) int64 sorted distinct flat indices (row * 112 + col) of the 112x112 pixels that hold `view`'s points."""
    return np.unique(view.grid2[:, 0].astype(np.int64) * GRID_2D + view.grid2[:, 1])


class TeacherCache:
    """The frozen teacher's features at the pixels that hold points, per (view key, colour source): (P, 512)
    float16 in `point_pixels` order, on `device`. Kept while the cache holds fewer than `max_bytes`."""

    def __init__(self, teacher: Encoder2D, max_bytes: int, device: str | torch.device = "cpu") -> None:
        self.teacher, self.max_bytes, self.device = teacher.eval().requires_grad_(False), max_bytes, device
        self._kept: dict[tuple[int, int], torch.Tensor] = {}
        self.bytes = 0
        self.computed = 0

    def has(self, key: int, source: int) -> bool:
        return (key, source) in self._kept

    def features(self, view: View, source: int, crop: Callable[[], torch.Tensor] | None = None) -> torch.Tensor:
        """(P,512) float16 teacher features of `view` in colour `source` at `point_pixels(view)`. The crop is
        `view.crop`, or `crop()` when the view was read without it; needed only when not kept."""
        kept = self._kept.get((view.key, source))
        if kept is not None:
            return kept
        image = view.crop if view.crop is not None else crop() if crop is not None else None
        if image is None:
            raise ValueError(f"view {view.key}: the teacher features are not cached and no crop was given")
        idx = torch.from_numpy(point_pixels(view)).to(self.device)
        out = teacher_features(self.teacher, image[None].to(self.device))[0].flatten(1)[:, idx].T.to(torch.float16)
        out = out.contiguous()
        self.computed += 1
        size = out.numel() * out.element_size()
        if self.bytes + size <= self.max_bytes:
            self._kept[(view.key, source)] = out
            self.bytes += size
        return out


def distill_term(f: torch.Tensor, batch: torch.Tensor, views: Sequence[View], targets: Sequence[torch.Tensor],
                 domain: DomainAdaptor, semantic: SemanticAdaptor, max_pixels: int, generator: torch.Generator
                 ) -> torch.Tensor:
    """Mean over the batch's views of L_2D-3D. f (N,z) point features of the batch, batch (N,) view index, views
    the batch's views, targets[b] (P_b,512) the teacher's features of view b at `point_pixels(views[b])`
    (`TeacherCache.features`)."""
    if len(targets) != len(views):
        raise ValueError(f"{len(views)} views but {len(targets)} teacher feature sets")
    device = f.device
    grids = []
    for b, v in enumerate(views):
        grid, _ = scatter_to_grid(f[batch == b], torch.from_numpy(v.grid3).to(device), GRID_3D)
        grids.append(grid)
    f3_map = semantic(torch.stack(grids))  # (B,z,112,112)
    losses = []
    for b, v in enumerate(views):
        idx = torch.from_numpy(point_pixels(v)).to(device)
        if len(targets[b]) != len(idx):
            raise ValueError(f"view {v.key}: {len(targets[b])} teacher features for {len(idx)} pixels")
        keep = torch.arange(len(idx), device=device)
        if len(idx) > max_pixels:  # the pixels distill_loss would draw, drawn before the domain adaptor runs
            keep = torch.randperm(len(idx), generator=generator)[:max_pixels].to(device)
        f3 = f3_map[b].flatten(1)[:, idx[keep]].T
        f2 = domain.per_pixel(targets[b][keep].to(f3.dtype))
        losses.append(distill_loss(f3, f2, max_pixels=max_pixels, generator=generator) / math.log(max(len(keep), 2)))
    return torch.stack(losses).mean()
