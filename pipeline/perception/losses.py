"""Losses of the part perception network that need more than a line of torch (docs/conventions.md §10).

- `npcs_loss`: GAPartNet's symmetry-aware NPCS loss: per point 5·d² if d² <= 0.01 else sqrt(d²) - 0.05 (the two
  meet at d² = 0.01), mean over a ground-truth instance, minimum over the instance class's symmetry group, mean over
  instances.
- `dice_loss`: a soft Dice loss of the semantic head, per class over a batch's points, mean over the classes its
  labels hold, so every class present weighs the same whatever its number of points (`sem_dice_weight`; no
  profile uses it: tried on `quick`'s validation views and not kept, docs/conventions.md §10).
- `distill_loss`: L_2D-3D as a contrastive (InfoNCE) loss between the 3D features and the adapted 2D features of
  the pixels that hold points: each pixel's 3D feature must be closer (cosine) to its own pixel's 2D feature than to
  the other pixels'. A loss of plain distances could be driven to zero by both adaptors collapsing to a constant;
  this one cannot: a constant 3D feature (or 2D feature) scores at least log(P), a discriminative one less.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.assets.taxonomy import symmetry_group

_GROUPS: dict[int, torch.Tensor] = {}


def _group(part_class: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    if part_class not in _GROUPS:
        _GROUPS[part_class] = torch.from_numpy(np.asarray(symmetry_group(part_class)))
    return _GROUPS[part_class].to(dtype=dtype, device=device)


def npcs_point_loss(d2: torch.Tensor) -> torch.Tensor:
    """Per-point NPCS loss of squared distances d2 (...): 5·d² up to d² = 0.01, sqrt(d²) - 0.05 beyond."""
    return torch.where(d2 <= 0.01, 5.0 * d2, torch.sqrt(d2.clamp_min(1e-12)) - 0.05)


def npcs_loss(pred: torch.Tensor, target: torch.Tensor, instance: torch.Tensor, instance_class: torch.Tensor
              ) -> torch.Tensor:
    """Symmetry-aware NPCS loss.

    pred, target (N,3) NPCS (unitless, within ±0.5); instance (N,) int64 instance index, negative for points of no
    part (ignored); instance_class (I,) int64 part class 1-9 of each instance index. For each instance the target
    is rotated by every R of its class's symmetry group (canonical frame); the loss is the smallest mean over the
    instance's points. Returns the mean over the instances present (0 when there is none)."""
    if pred.shape != target.shape or pred.ndim != 2 or pred.shape[1] != 3 or instance.shape != pred.shape[:1]:
        raise ValueError(f"pred/target must be (N,3) and instance (N,), got {tuple(pred.shape)}, "
                         f"{tuple(target.shape)}, {tuple(instance.shape)}")
    losses = []
    for i in torch.unique(instance[instance >= 0]).tolist():
        m = instance == i
        group = _group(int(instance_class[i]), pred.dtype, pred.device)  # (G,3,3)
        rotated = torch.einsum("gij,kj->gki", group, target[m])  # (G,K,3): R · t for every R
        d2 = ((pred[m][None] - rotated) ** 2).sum(-1)  # (G,K)
        losses.append(npcs_point_loss(d2).mean(1).min())
    return torch.stack(losses).mean() if losses else pred.sum() * 0.0


def dice_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Soft Dice loss of logits (N,C) against labels (N,) int in [0, C): with p = softmax(logits), per class c
    1 - 2·Σ p_c·[y = c] / (Σ p_c + Σ [y = c]), averaged over the classes that `labels` hold (a class with no point
    adds nothing). 0 for a perfect prediction, at most 1."""
    if logits.ndim != 2 or labels.shape != logits.shape[:1]:
        raise ValueError(f"logits must be (N,C) and labels (N,), got {tuple(logits.shape)} and {tuple(labels.shape)}")
    p = logits.softmax(1)
    onehot = F.one_hot(labels.long(), logits.shape[1]).to(p.dtype)
    present = onehot.sum(0) > 0
    if not bool(present.any()):
        return logits.sum() * 0.0
    dice = 2 * (p * onehot).sum(0) / (p.sum(0) + onehot.sum(0)).clamp_min(1e-12)
    return (1 - dice[present]).mean()


def distill_loss(f3: torch.Tensor, f2: torch.Tensor, temperature: float = 0.07, max_pixels: int = 2048,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """L_2D-3D over P pixels that hold points: f3 (P,z) the 3D features laid on the pixel grid (through the
    semantic adaptor), f2 (P,z) the frozen teacher's features there (through the domain adaptor). InfoNCE with
    cosine similarity / `temperature`, row i's positive being pixel i. At most `max_pixels` pixels are used,
    drawn with `generator` (deterministic for a seeded generator)."""
    if f3.shape != f2.shape or f3.ndim != 2:
        raise ValueError(f"f3 and f2 must both be (P,z), got {tuple(f3.shape)} and {tuple(f2.shape)}")
    if len(f3) > max_pixels:
        keep = torch.randperm(len(f3), generator=generator)[:max_pixels].to(f3.device)
        f3, f2 = f3[keep], f2[keep]
    logits = F.normalize(f3, dim=1) @ F.normalize(f2, dim=1).T / temperature
    return F.cross_entropy(logits, torch.arange(len(f3), device=f3.device))


def offset_loss(pred: torch.Tensor, target: torch.Tensor, instance: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """PointGroup's offset losses over the points of a part (instance >= 0): L1 of pred - target, summed over xyz
    and averaged over points, and the direction loss, minus the mean cosine between pred and target. pred, target
    (N,3) unit-ball units (target = instance centre - point); instance (N,)."""
    m = instance >= 0
    if not bool(m.any()):
        zero = pred.sum() * 0.0
        return zero, zero
    l1 = (pred[m] - target[m]).abs().sum(1).mean()
    cos = F.cosine_similarity(pred[m], target[m], dim=1, eps=1e-8)
    return l1, -cos.mean()


def soft_iou_target(iou: torch.Tensor, low: float = 0.25, high: float = 0.75) -> torch.Tensor:
    """ScoreNet's target from a proposal's best IoU with a ground-truth instance: 0 up to `low`, 1 from `high`,
    linear between."""
    return ((iou - low) / (high - low)).clamp(0.0, 1.0)
