"""The training losses of a batch of views for `models.perception_net.PerceptionNet` (docs/conventions.md §10):
per-point features through the voxels, the point heads' losses, and after their warm-up ScoreNet's and the NPCS
head's on proposals from dual-set clustering of the predictions (never of the ground truth)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from models.heads import NPCSHead
from models.perception_net import PerceptionNet
from pipeline.perception.clustering import dual_set_proposals, mask_iou
from pipeline.perception.losses import npcs_loss, offset_loss, soft_iou_target
from pipeline.perception.voxels import devoxelize, grid_size, proposal_voxels, voxelize


@dataclass
class Batch:
    """Views concatenated over points: xyz (N,3) unit ball, rgb (N,3) in [0,1], batch (N,) view index, and the
    labels sem (N,) 0-9, ins (N,) instance id unique over the batch (-1 none), npcs (N,3), ins_class (I,) 1-9."""

    xyz: torch.Tensor
    rgb: torch.Tensor
    batch: torch.Tensor
    sem: torch.Tensor
    ins: torch.Tensor
    npcs: torch.Tensor
    ins_class: torch.Tensor


def point_features(net: PerceptionNet, x: Batch, voxel: float = 0.02) -> torch.Tensor:
    """(N,z) per-point features of a batch of views (voxelised at `voxel`, unit-ball units)."""
    idx, feats, inverse = voxelize(x.xyz, torch.cat([x.xyz, x.rgb], 1), voxel, x.batch)
    return devoxelize(net.voxel_features(idx, feats, grid_size(voxel, net.levels), int(x.batch.max()) + 1), inverse)


def proposals(xyz: torch.Tensor, offsets: torch.Tensor, labels: torch.Tensor, batch: torch.Tensor,
              radius: float = 0.03, min_points: int = 5, max_proposals: int = 64) -> list[torch.Tensor]:
    """Dual-set proposals of every view (point indices into the batch), at most `max_proposals`, largest first."""
    out: list[torch.Tensor] = []
    for b in torch.unique(batch).tolist():
        pts = torch.nonzero(batch == b).squeeze(1)
        for p in dual_set_proposals(xyz[pts].detach().cpu().numpy(), offsets[pts].detach().cpu().numpy(),
                                    labels[pts].cpu().numpy(), radius, min_points):
            out.append(pts[torch.from_numpy(p).to(pts.device)])
    out.sort(key=len, reverse=True)
    return out[:max_proposals]


def batch_losses(net: PerceptionNet, x: Batch, with_score: bool, with_npcs: bool, voxel: float = 0.02,
                 radius: float = 0.03, min_points: int = 5, max_proposals: int = 64, f: torch.Tensor | None = None,
                 class_weight: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Every loss term of the batch: sem (cross-entropy), offset_l1, offset_dir, and after their warm-up score
    (BCE against the soft IoU target) and npcs (symmetry-aware, on the points of each proposal's matched
    ground-truth instance, in that instance's class channel). `f`: the batch's point features if the caller has
    them already (`point_features`; distillation uses them too). `class_weight` (10,): weights of the semantic
    cross-entropy (None: plain)."""
    if f is None:
        f = point_features(net, x, voxel)
    sem_logits, offsets = net.heads(f)
    out = {"sem": F.cross_entropy(sem_logits, x.sem.long(), weight=class_weight)}
    centre = torch.zeros_like(x.xyz)
    for i in torch.unique(x.ins[x.ins >= 0]).tolist():
        m = x.ins == i
        centre[m] = x.xyz[m].mean(0)
    out["offset_l1"], out["offset_dir"] = offset_loss(offsets, centre - x.xyz, x.ins)
    zero = f.sum() * 0.0
    out["score"] = out["npcs"] = zero
    if not (with_score or with_npcs):
        return out
    props = proposals(x.xyz, offsets, sem_logits.argmax(1), x.batch, radius, min_points, max_proposals)
    if not props:
        return out
    idx, vfeat, inverse, point_index = proposal_voxels(x.xyz, f, props)
    n_points = len(x.xyz)
    masks = np.zeros((len(props), n_points), bool)
    for k, p in enumerate(props):
        masks[k, p.cpu().numpy()] = True
    gt_ids = torch.unique(x.ins[x.ins >= 0])
    ins_np = x.ins.cpu().numpy()
    gt_masks = np.stack([ins_np == g for g in gt_ids.tolist()]) if len(gt_ids) else np.zeros((0, n_points))
    iou = mask_iou(masks, gt_masks) if len(gt_ids) else np.zeros((len(props), 0))
    best = torch.from_numpy(iou.max(1) if iou.shape[1] else np.zeros(len(props))).to(f.device)
    if with_score:
        logits = net.scorenet(idx, vfeat, len(props))
        out["score"] = F.binary_cross_entropy_with_logits(logits, soft_iou_target(best).to(logits.dtype))
    if with_npcs and iou.shape[1]:
        pred_all = net.npcs(idx, vfeat, len(props), inverse)  # (sum n_k, 9, 3)
        which = torch.cat([torch.full((len(p),), k, device=f.device) for k, p in enumerate(props)])
        match = torch.from_numpy(iou.argmax(1)).to(f.device)
        gt_of_entry = gt_ids[match[which]]
        keep = (best[which] > 0.5) & (x.ins[point_index] == gt_of_entry)
        if bool(keep.any()):
            cls = x.ins_class[gt_of_entry[keep]]
            pred = NPCSHead.select(pred_all[keep], cls)
            entry_instance = which[keep]  # one NPCS group per proposal
            out["npcs"] = npcs_loss(pred, x.npcs[point_index[keep]].to(pred.dtype), entry_instance,
                                    x.ins_class[gt_ids[match]])
    return out
