"""The training losses of a batch of views for `models.perception_net.PerceptionNet` (docs/conventions.md §10),
computed from the one forward pass (`pipeline.perception.forward.forward`, the path inference takes too): the point
heads' losses, and with the heads on ScoreNet's and the NPCS head's on the proposals of the predictions (the same
foreground rule and clustering as inference; never the ground truth), each proposal matched to the ground-truth
instance it overlaps most."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from models.heads import NPCSHead
from models.perception_net import PerceptionNet
from pipeline.perception.clustering import mask_iou
from pipeline.perception.forward import Batch, ForwardConfig, Outputs, forward
from pipeline.perception.losses import dice_loss, npcs_loss, offset_loss, soft_iou_target

__all__ = ["Batch", "batch_losses", "output_losses"]


def output_losses(out: Outputs, x: Batch, class_weight: torch.Tensor | None = None, dice_weight: float = 0.0
                  ) -> dict[str, torch.Tensor]:
    """Every loss term of a forward pass `out` of batch `x`: sem (cross-entropy on the raw logits, weighted by
    `class_weight` (10,), None: plain; plus `dice_weight` · their soft Dice loss, `losses.dice_loss`), offset_l1,
    offset_dir, and when the pass ran the heads score (BCE against the soft IoU target of each proposal's best IoU
    with a ground-truth instance) and npcs (symmetry-aware, on the points of each proposal that belong to its
    matched instance, IoU > 0.5, in that instance's class channel)."""
    terms = {"sem": F.cross_entropy(out.sem_logits, x.sem.long(), weight=class_weight)}
    if dice_weight:
        terms["sem"] = terms["sem"] + dice_weight * dice_loss(out.sem_logits, x.sem)
    centre = torch.zeros_like(x.xyz)
    for i in torch.unique(x.ins[x.ins >= 0]).tolist():
        m = x.ins == i
        centre[m] = x.xyz[m].mean(0)
    terms["offset_l1"], terms["offset_dir"] = offset_loss(out.offsets, centre - x.xyz, x.ins)
    zero = out.f.sum() * 0.0
    terms["score"] = terms["npcs"] = zero
    if not out.has_heads:
        return terms
    assert out.score_logits is not None and out.npcs_all is not None and out.which is not None
    assert out.point_index is not None
    props, device = out.proposals, out.f.device
    n_points = len(x.xyz)
    masks = np.zeros((len(props), n_points), bool)
    for k, p in enumerate(props):
        masks[k, p.cpu().numpy()] = True
    gt_ids = torch.unique(x.ins[x.ins >= 0])
    ins_np = x.ins.cpu().numpy()
    gt_masks = np.stack([ins_np == g for g in gt_ids.tolist()]) if len(gt_ids) else np.zeros((0, n_points), bool)
    iou = mask_iou(masks, gt_masks) if len(gt_ids) else np.zeros((len(props), 0))
    best = torch.from_numpy(iou.max(1) if iou.shape[1] else np.zeros(len(props))).to(device)
    terms["score"] = F.binary_cross_entropy_with_logits(out.score_logits,
                                                        soft_iou_target(best).to(out.score_logits.dtype))
    if iou.shape[1]:
        which, point_index = out.which, out.point_index
        match = torch.from_numpy(iou.argmax(1)).to(device)
        gt_of_entry = gt_ids[match[which]]
        keep = (best[which] > 0.5) & (x.ins[point_index] == gt_of_entry)
        if bool(keep.any()):
            cls = x.ins_class[gt_of_entry[keep]]
            pred = NPCSHead.select(out.npcs_all[keep], cls)
            terms["npcs"] = npcs_loss(pred, x.npcs[point_index[keep]].to(pred.dtype), which[keep],
                                      x.ins_class[gt_ids[match]])
    return terms


def batch_losses(net: PerceptionNet, x: Batch, heads: bool, cfg: ForwardConfig | None = None,
                 class_weight: torch.Tensor | None = None, dice_weight: float = 0.0) -> dict[str, torch.Tensor]:
    """`forward` then `output_losses`: every loss term of batch `x` (the heads' terms when `heads`)."""
    return output_losses(forward(net, x, cfg or ForwardConfig(), heads), x, class_weight, dice_weight)
