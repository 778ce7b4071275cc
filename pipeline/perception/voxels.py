"""Points to sparse voxels and back, and points to the pixel grid of the distillation crop (docs/conventions.md
§10). Lengths are in the unit-ball frame: xyz = (camera xyz - center) / radius, so every point lies in [-1, 1]^3.
"""

from __future__ import annotations

import math

import torch


def grid_size(voxel: float, levels: int) -> int:
    """Cells along each axis of the grid over [-1, 1] at voxel size `voxel`, padded up to a multiple of
    2^(levels-1) so that every level of a `levels`-deep UNet halves it exactly (a 100^3 grid would leave one cell
    at level 7; it becomes 128^3)."""
    step = 2 ** (levels - 1)
    return int(math.ceil(math.ceil(2.0 / voxel) / step) * step)


def unique_rows(keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """`torch.unique(keys, dim=0, return_inverse=True)` for (N,D) non-negative int64 rows, through one int64 key
    per row (mixed radix, so the numeric order of the keys is the rows' lexicographic order and the result is the
    same): `unique(dim=0)` sorts rows and costs ~10x more. Returns the sorted distinct rows (M,D) and inverse (N,)."""
    if keys.ndim != 2 or len(keys) == 0:
        return torch.unique(keys, dim=0, return_inverse=True)
    if bool((keys < 0).any()):
        raise ValueError("unique_rows needs non-negative rows")
    radix = keys.max(0).values + 1
    if float(torch.prod(radix.to(torch.float64))) >= 2.0 ** 62:
        return torch.unique(keys, dim=0, return_inverse=True)
    flat = torch.zeros(len(keys), dtype=torch.int64, device=keys.device)
    for d in range(keys.shape[1]):
        flat = flat * radix[d] + keys[:, d]
    uniq_flat, inverse = torch.unique(flat, return_inverse=True)
    rows = torch.empty(len(uniq_flat), keys.shape[1], dtype=torch.int64, device=keys.device)
    rest = uniq_flat
    for d in range(keys.shape[1] - 1, -1, -1):
        rows[:, d] = rest % radix[d]
        rest = rest // radix[d]
    return rows, inverse


def voxelize(xyz: torch.Tensor, features: torch.Tensor, voxel: float, batch: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mean-pool point features into voxels.

    xyz (N,3) unit-ball coordinates, features (N,C), voxel size (unit-ball units), batch (N,) int64 sample index
    (default 0). Returns indices (M,4) int32 contiguous (batch, i, j, k), grid axis d holding coordinate d of xyz
    (spconv's layout, spatial shape `grid_size` cubed), voxel features (M,C) (the mean of their points) and
    inverse (N,) int64, the voxel of every point, for `devoxelize`."""
    if xyz.ndim != 2 or xyz.shape[1] != 3 or features.shape[0] != xyz.shape[0]:
        raise ValueError(f"xyz must be (N,3) with (N,C) features, got {tuple(xyz.shape)}, {tuple(features.shape)}")
    if xyz.abs().max() > 1.0 + 1e-6:
        raise ValueError("xyz must lie in the unit ball frame, within [-1, 1]")
    b = torch.zeros(len(xyz), dtype=torch.int64, device=xyz.device) if batch is None else batch.to(torch.int64)
    cells = torch.floor((xyz.to(torch.float64) + 1.0) / voxel).to(torch.int64).clamp_(0, int(math.ceil(2 / voxel)) - 1)
    uniq, inverse = unique_rows(torch.cat([b[:, None], cells], 1))
    summed = torch.zeros(len(uniq), features.shape[1], dtype=features.dtype, device=features.device)
    summed.index_add_(0, inverse, features)
    counts = torch.bincount(inverse, minlength=len(uniq)).to(features.dtype)
    return uniq.to(torch.int32).contiguous(), summed / counts[:, None], inverse


def devoxelize(voxel_features: torch.Tensor, inverse: torch.Tensor) -> torch.Tensor:
    """(N,C) per-point features: each point takes its voxel's feature; voxel_features (M,C), inverse (N,)."""
    return voxel_features[inverse]


def crop_pixels(pixel: torch.Tensor, top: int, left: int, side: int, size: int = 223) -> torch.Tensor:
    """Image pixels (N,2) int (row, col) -> their pixel (N,2) int64 on the `size` x `size` grid of the square crop
    of `side` image pixels at (top, left); pixel centres map to pixel centres. Points outside the crop raise."""
    rc = (pixel.to(torch.float64) - torch.tensor([top, left], dtype=torch.float64, device=pixel.device) + 0.5) \
        * (size / side)
    out = torch.floor(rc).to(torch.int64)
    if (out < 0).any() or (out >= size).any():
        raise ValueError("a point's pixel lies outside the crop")
    return out


def scatter_to_grid(features: torch.Tensor, grid_pixel: torch.Tensor, size: int = 223
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """Lay per-point features (N,C) on a (C, size, size) grid at their grid pixels (N,2) (row, col); a pixel that
    several points fall on gets their mean. Returns the grid and the (size, size) bool mask of pixels that hold
    points (where L_2D-3D is evaluated)."""
    flat = grid_pixel[:, 0] * size + grid_pixel[:, 1]
    summed = torch.zeros(size * size, features.shape[1], dtype=features.dtype, device=features.device)
    summed.index_add_(0, flat, features)
    counts = torch.bincount(flat, minlength=size * size)
    grid = summed / counts.clamp_min(1)[:, None].to(features.dtype)
    return grid.T.reshape(features.shape[1], size, size), (counts > 0).reshape(size, size)


def proposal_voxels(xyz: torch.Tensor, features: torch.Tensor, proposals: list[torch.Tensor], size: int = 50,
                    min_cell: float = 0.0, positions: bool = False
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every proposal on its own `size`^3 grid, as one batch of voxels (ScoreNet, the NPCS head).

    xyz (N,3), features (N,C), proposals: K (n_k,) int64 point-index tensors. Each proposal's points are scaled
    into [0, size) by their bounding box (its longest side spans the grid; aspect kept), but a cell is never
    smaller than `min_cell` (unit-ball units; GAPartNet caps the scale at 50 cells per unit, i.e. 0.02): a small
    proposal stretched over the whole grid would leave its voxels without neighbours. With `positions`, three
    channels follow the features: each point's position in its proposal's bounding box, (p - box centre) / the
    box's longest side (unitless, within ±0.5), what the NPCS head needs to place a point within a part larger
    than its UNet's receptive field. Returns indices (M,4) int32 (proposal, i, j, k), voxel features (M,C) or
    (M,C+3) (means), inverse (sum n_k,) the voxel of each listed point, and point_index (sum n_k,) the point each
    listed entry is."""
    if not proposals:
        raise ValueError("no proposals")
    point_index = torch.cat([p.to(torch.int64) for p in proposals])
    which = torch.cat([torch.full((len(p),), k, dtype=torch.int64, device=xyz.device)
                       for k, p in enumerate(proposals)])
    p = xyz[point_index].to(torch.float64)
    lo = torch.stack([xyz[q].to(torch.float64).min(0).values for q in proposals])[which]
    hi = torch.stack([xyz[q].to(torch.float64).max(0).values for q in proposals])[which]
    longest = (hi - lo).max(1, keepdim=True).values
    cell = (longest / size).clamp_min(max(min_cell, 1e-12))
    cells = torch.floor((p - lo) / cell).to(torch.int64).clamp_(0, size - 1)
    uniq, inverse = unique_rows(torch.cat([which[:, None], cells], 1))
    entry = features[point_index]
    if positions:
        entry = torch.cat([entry, ((p - (lo + hi) / 2) / longest.clamp_min(1e-12)).to(features.dtype)], 1)
    summed = torch.zeros(len(uniq), entry.shape[1], dtype=features.dtype, device=features.device)
    summed.index_add_(0, inverse, entry)
    counts = torch.bincount(inverse, minlength=len(uniq)).to(features.dtype)
    return uniq.to(torch.int32).contiguous(), summed / counts[:, None], inverse, point_index
