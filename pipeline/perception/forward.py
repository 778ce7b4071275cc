"""The one forward path of `models.perception_net.PerceptionNet` (docs/conventions.md §10), shared by training
(`batch_losses.batch_losses`), validation and inference (`pipeline.evaluation.inference.predict_view`): per-point
features through the voxels, the semantic and offset heads, the foreground rule, dual-set clustering of the
foreground by predicted class, the proposals' voxels, ScoreNet and the NPCS head. Nothing here reads a label.

- **Foreground rule** (`foreground`): the foreground score of a point is 1 - p(others), with p read from the
  *calibrated* logits (`PointHeads.calibrated`: the semantic logits minus the log class weights the loss was
  weighted with, so the probabilities are those of the unweighted data); a point below `fg_threshold` (0.4, the
  seed's) is background, every other point takes its most likely part class.
- **Proposals** (`proposals`): `dual_set_proposals` per view on the predicted labels; when a batch holds more than
  `max_proposals`, a class-stratified choice keeps them (`stratified`: round robin over the predicted classes,
  largest first within a class), so handles, buttons and knobs are trained beside doors and drawers.
- **Proposal voxels**: `voxels.proposal_voxels` with the cell floored at `proposal_cell` (GAPartNet's cap).
  ScoreNet reads the point features; the NPCS head reads them and each point's position in its proposal's box
  (GAPartNet's NPCS head reads the features alone; with its 2-level UNet a point of a door cannot see the door's
  far edge, so it cannot tell where on the door it is: docs §10).
- **Test-time views** (`views` > 1, inference only): the point heads also read the view mirrored and turned about
  the camera's vertical axis (`TEST_TIME_TRANSFORMS`, the augmentations training draws from); the semantic logits
  are averaged and each pass's offsets turned back into the view's frame before they are averaged. Everything
  after the point heads (foreground rule, clustering, ScoreNet, NPCS) runs once, on the view as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from models.perception_net import PerceptionNet
from pipeline.perception.clustering import dual_set_proposals
from pipeline.perception.voxels import devoxelize, grid_size, proposal_voxels, voxelize


@dataclass(frozen=True)
class ForwardConfig:
    """Every setting of the forward path, the one source of them for training, validation and inference."""

    voxel_size: float = 0.02
    """unit-ball units (the seed's 100^3 grid)"""
    radius: float = 0.03
    """clustering radius, unit-ball units"""
    min_points: int = 5
    """smallest proposal"""
    fg_threshold: float = 0.4
    """a point is foreground when its calibrated 1 - p(others) is at least this"""
    max_proposals: int | None = None
    """proposals a batch keeps for ScoreNet and the NPCS head (class-stratified); None: every one (inference)"""
    proposal_cell: float = 0.02
    """floor of a proposal grid cell, unit-ball units (GAPartNet: at most 50 cells per unit)"""


def _turn(degrees: float, mirror: bool = False) -> np.ndarray:
    """(3,3) a turn about the camera's vertical axis (y) by `degrees`, after x -> -x when `mirror`."""
    a = np.radians(degrees)
    turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    return turn @ np.diag([-1.0, 1.0, 1.0]) if mirror else turn


TEST_TIME_TRANSFORMS: tuple[np.ndarray, ...] = (
    _turn(0), _turn(0, True), _turn(15), _turn(-15), _turn(15, True), _turn(-15, True), _turn(30), _turn(-30, True))
"""The orthogonal maps (3,3) of the test-time views, in order (`forward(..., views=n)` takes the first n): the view
itself, mirrored, turned by ±15° about the camera's vertical axis, both mirrored, then ±30° (within training's
augmentation: ±30°, mirror with probability 0.5). Chosen on validation (docs/conventions.md §10)."""


@dataclass
class Batch:
    """Views concatenated over points: xyz (N,3) unit ball, rgb (N,3) in [0,1], batch (N,) view index, and the
    labels sem (N,) 0-9, ins (N,) instance id unique over the batch (-1 none), npcs (N,3), ins_class (I,) 1-9
    (empty for inference; `forward` never reads them)."""

    xyz: torch.Tensor
    rgb: torch.Tensor
    batch: torch.Tensor
    sem: torch.Tensor
    ins: torch.Tensor
    npcs: torch.Tensor
    ins_class: torch.Tensor


@dataclass
class Outputs:
    """What one forward pass of a batch gives: point features f (N,z), semantic logits (N,10) (raw, as the loss
    reads them), offsets (N,3), the calibrated foreground score fg (N,) and the predicted labels sem (N,) 0-9 (0:
    background) of the foreground rule; the K proposals (point-index tensors into the batch) with their predicted
    classes (K,) (majority of `sem`); and with the heads on, ScoreNet's logits (K,), the NPCS head's output for
    every listed point (sum n_k, 9, 3), which proposal each listed entry belongs to (sum n_k,) and the point it is
    (sum n_k,)."""

    f: torch.Tensor
    sem_logits: torch.Tensor
    offsets: torch.Tensor
    fg: torch.Tensor
    sem: torch.Tensor
    proposals: list[torch.Tensor] = field(default_factory=list)
    classes: torch.Tensor | None = None
    score_logits: torch.Tensor | None = None
    npcs_all: torch.Tensor | None = None
    which: torch.Tensor | None = None
    point_index: torch.Tensor | None = None

    @property
    def has_heads(self) -> bool:
        return self.score_logits is not None


def point_features(net: PerceptionNet, x: Batch, voxel: float = 0.02) -> torch.Tensor:
    """(N,z) per-point features of a batch of views (voxelised at `voxel`, unit-ball units)."""
    idx, feats, inverse = voxelize(x.xyz, torch.cat([x.xyz, x.rgb], 1), voxel, x.batch)
    return devoxelize(net.voxel_features(idx, feats, grid_size(voxel, net.levels), int(x.batch.max()) + 1), inverse)


def averaged_point_heads(net: PerceptionNet, x: Batch, voxel: float, views: int
                          ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The point heads over `views` transforms of batch `x` (`TEST_TIME_TRANSFORMS[:views]`): the point features
    of the untransformed batch (N,z), the mean semantic logits (N,10) and the mean offsets (N,3), each pass's
    offsets o' (predicted in its transformed frame, xyz' = xyz Aᵀ) turned back by o = o' A. views = 1: one plain
    pass."""
    if not 1 <= views <= len(TEST_TIME_TRANSFORMS):
        raise ValueError(f"test-time views must be 1 to {len(TEST_TIME_TRANSFORMS)}, got {views}")
    f = point_features(net, x, voxel)
    logits, offsets = net.heads(f)
    for A_np in TEST_TIME_TRANSFORMS[1:views]:
        A = torch.as_tensor(A_np, dtype=x.xyz.dtype, device=x.xyz.device)
        turned = Batch(x.xyz @ A.T, x.rgb, x.batch, x.sem, x.ins, x.npcs, x.ins_class)
        more_logits, more_offsets = net.heads(point_features(net, turned, voxel))
        logits, offsets = logits + more_logits, offsets + more_offsets @ A
    return f, logits / views, offsets / views


def foreground(logits: torch.Tensor, calibrated_logits: torch.Tensor, threshold: float
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """The foreground rule: the semantic head's logits (N,10) as the class-weighted loss trained them and their
    calibrated form (the weighting undone) -> foreground score 1 - p(others) (N,) of the calibrated probabilities,
    and labels (N,) int64: 0 below `threshold`, else the part class (1-9) of the highest weighted logit. The
    foreground test reads unbiased probabilities; among the parts the weighted logits decide, since they are what
    the balanced loss made fair to the rare classes (the calibrated ones hand a rare part's points to the frequent
    parts: validation mAP 17.9 / 18.4 / 20.4 -> 18.6 / 24.2 / 26.2 for `quick`'s three networks, docs §10)."""
    prob = torch.softmax(calibrated_logits.detach(), 1)
    fg = 1.0 - prob[:, 0]
    part = logits.detach()[:, 1:].argmax(1) + 1
    return fg, torch.where(fg >= threshold, part, torch.zeros_like(part))


def stratified(classes: list[int], sizes: list[int], limit: int | None) -> list[int]:
    """Indices of the proposals to keep, at most `limit` (None: all, in their order): round robin over the
    classes (ascending), each class's proposals largest first (ties: the earlier), so every class present keeps
    proposals before any class keeps a second one. Returned in ascending index order."""
    if limit is None or len(classes) <= limit:
        return list(range(len(classes)))
    queues = {c: sorted((k for k in range(len(classes)) if classes[k] == c), key=lambda k: (-sizes[k], k))
              for c in sorted(set(classes))}
    kept: list[int] = []
    depth = 0
    while len(kept) < limit:
        for c in queues:
            if depth < len(queues[c]) and len(kept) < limit:
                kept.append(queues[c][depth])
        depth += 1
    return sorted(kept)


def proposals(xyz: torch.Tensor, offsets: torch.Tensor, labels: torch.Tensor, batch: torch.Tensor,
              cfg: ForwardConfig) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Dual-set proposals of every view of the batch on the predicted `labels` (N,) and their majority classes (K,)
    int64; at most `cfg.max_proposals`, chosen by `stratified`."""
    out: list[torch.Tensor] = []
    classes: list[int] = []
    lab_np = labels.cpu().numpy()
    for b in torch.unique(batch).tolist():
        pts = torch.nonzero(batch == b).squeeze(1)
        pts_np = pts.cpu().numpy()
        for p in dual_set_proposals(xyz[pts].detach().cpu().numpy(), offsets[pts].detach().cpu().numpy(),
                                    lab_np[pts_np], cfg.radius, cfg.min_points):
            out.append(pts[torch.from_numpy(p).to(pts.device)])
            classes.append(int(np.bincount(lab_np[pts_np[p]], minlength=10)[1:].argmax() + 1))
    keep = stratified(classes, [len(p) for p in out], cfg.max_proposals)
    return [out[k] for k in keep], torch.tensor([classes[k] for k in keep], dtype=torch.int64,
                                                device=xyz.device)


def forward(net: PerceptionNet, x: Batch, cfg: ForwardConfig, heads: bool = True, f: torch.Tensor | None = None,
            views: int = 1) -> Outputs:
    """One pass of the network over batch `x`: the point heads always, and with `heads` the proposals, ScoreNet
    and the NPCS head. `f`: the batch's point features when the caller has them already. `views` > 1: the point
    heads averaged over that many test-time views (`averaged_point_heads`; inference only, `f` not given)."""
    if views > 1:
        if f is not None:
            raise ValueError("test-time views compute their own point features: pass f or views, not both")
        f, sem_logits, offsets = averaged_point_heads(net, x, cfg.voxel_size, views)
    else:
        if f is None:
            f = point_features(net, x, cfg.voxel_size)
        sem_logits, offsets = net.heads(f)
    fg, sem = foreground(sem_logits, net.heads.calibrated(sem_logits), cfg.fg_threshold)
    out = Outputs(f, sem_logits, offsets, fg, sem)
    if not heads:
        return out
    props, classes = proposals(x.xyz, offsets, sem, x.batch, cfg)
    out.proposals, out.classes = props, classes
    if not props:
        return out
    idx, vfeat, inverse, point_index = proposal_voxels(x.xyz, f, props, min_cell=cfg.proposal_cell, positions=True)
    out.score_logits = net.scorenet(idx, vfeat[:, :f.shape[1]], len(props))
    out.npcs_all = net.npcs(idx, vfeat, len(props), inverse)
    out.which = torch.cat([torch.full((len(p),), k, device=f.device) for k, p in enumerate(props)])
    out.point_index = point_index
    return out
