"""Part instances and poses of one view from the network's predictions only (docs/conventions.md §9, §10).

Per view: the one forward pass (`pipeline.perception.forward.forward`, the path training takes: features, point
heads, the calibrated foreground rule, dual-set clustering by predicted class, ScoreNet, the NPCS head), then
proposals with fewer than `min_points` points or a score below `score_threshold` (0.09) are dropped, NMS at
point-set IoU `nms_iou` (0.3), and the NPCS head's channel of each kept instance's predicted class. With
`test_time_views` > 1 the point heads are averaged over that many mirrored and turned copies of the view
(`forward.TEST_TIME_TRANSFORMS`) before the foreground rule. Nothing here reads a label.

Poses (`fit_pose`): RANSAC over Umeyama similarities from the predicted NPCS to the observed points (unit-ball
frame, inlier threshold in unit-ball units), the box from the inliers' NPCS extent, metric through the view's
centre and radius, the joint from the box by the class recipe (`pipeline.assets.recipes.joint_from_box`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from models.heads import NPCSHead
from models.perception_net import PerceptionNet
from pipeline.assets.recipes import joint_from_box
from pipeline.assets.taxonomy import PART_NAMES
from pipeline.geometry.face_box import fit_face
from pipeline.geometry.hinge_side import hinge_from_handle
from pipeline.geometry.similarity import ransac_similarity
from pipeline.perception.clustering import nms
from pipeline.perception.forward import Batch, ForwardConfig, Outputs, forward
from schemas.profile import Profile


@dataclass(frozen=True)
class InferenceConfig:
    """The forward path's settings (shared with training) and the seed's post-processing and pose-fit ones
    (docs/conventions.md §10)."""

    forward: ForwardConfig = field(default_factory=ForwardConfig)
    score_threshold: float = 0.09
    nms_iou: float = 0.3
    pose_min_points: int = 10
    inlier_threshold: float = 0.02
    """RANSAC inlier distance, unit-ball units"""
    ransac_iterations: int = 100
    extent_quantile: float = 1.0
    """the box's half extent per axis is this quantile of the inliers' |NPCS| (1: the maximum)"""
    face_classes: tuple[int, ...] = ()
    """part classes whose fitted box is then corrected by the face their points show (`face_box.fit_face`)"""
    hinge_classes: tuple[int, ...] = ()
    """hinged part classes whose hinge edge is then read off the fixed handles on them (`resolve_hinges`)"""
    test_time_views: int = 1
    """views of the point heads averaged (`forward.TEST_TIME_TRANSFORMS`; 1: the seed's single pass)"""


@dataclass
class ViewPrediction:
    """One view's predictions: sem (N,) 0-9 (0 background), fg_score (N,), and per kept instance K: masks (K,N)
    bool, classes (K,) 1-9, scores (K,), npcs (N,3) (each instance point's NPCS in its class channel, 0 elsewhere)."""

    sem: np.ndarray
    fg_score: np.ndarray
    masks: np.ndarray
    classes: np.ndarray
    scores: np.ndarray
    npcs: np.ndarray

    def point_instance(self) -> np.ndarray:
        """(N,) int the kept instance each point belongs to, -1 none; where instances share a point the
        higher-scored one (the earlier: they are in NMS order) owns it."""
        out = np.full(len(self.sem), -1, np.int64)
        for k in range(len(self.classes))[::-1]:
            out[self.masks[k]] = k
        return out


@dataclass
class PartPose:
    """A fitted part pose in the view's camera frame (metres): R (3,3) part axes as columns, t (3,) box centre,
    size (3,), scale s (metres per NPCS unit), the inlier mask over the instance's points, the joint (type, unit
    axis, a point on it; None for fixed parts) and whether the fit succeeded."""

    R: np.ndarray
    t: np.ndarray
    size: np.ndarray
    scale: float
    inliers: np.ndarray
    joint_type: str
    joint_axis: np.ndarray | None
    joint_origin: np.ndarray | None
    ok: bool = True
    reason: str = ""


def single_view_batch(xyz: np.ndarray, rgb: np.ndarray, device: str | torch.device = "cpu") -> Batch:
    """A `Batch` of one view for inference: xyz (N,3) unit ball, rgb (N,3) in [0,1]; the label fields are empty."""
    n = len(xyz)
    t = torch.from_numpy(np.asarray(xyz, np.float32)).to(device)
    return Batch(t, torch.from_numpy(np.asarray(rgb, np.float32)).to(device),
                 torch.zeros(n, dtype=torch.int64, device=device), torch.zeros(n, dtype=torch.int64, device=device),
                 torch.full((n,), -1, dtype=torch.int64, device=device), torch.zeros(n, 3, device=device),
                 torch.zeros(0, dtype=torch.int64, device=device))


def view_prediction(out: Outputs, cfg: InferenceConfig) -> ViewPrediction:
    """The instances of a one-view forward pass `out`: proposals scored at least `score_threshold`, NMS at
    `nms_iou`, each kept instance's points' NPCS in its predicted class's channel (a shared point: the
    higher-scored instance's)."""
    sem_np = out.sem.cpu().numpy().astype(np.int64)
    fg_np = out.fg.cpu().numpy().astype(np.float32)
    n = len(sem_np)
    empty = ViewPrediction(sem_np, fg_np, np.zeros((0, n), bool), np.zeros(0, np.int64), np.zeros(0, np.float32),
                           np.zeros((n, 3), np.float32))
    if not out.has_heads or not out.proposals:
        return empty
    assert out.score_logits is not None and out.npcs_all is not None and out.classes is not None
    assert out.which is not None and out.point_index is not None
    scores = torch.sigmoid(out.score_logits).cpu().numpy().astype(np.float32)
    classes = out.classes.cpu().numpy().astype(np.int64)
    masks = np.zeros((len(out.proposals), n), bool)
    for k, p in enumerate(out.proposals):
        masks[k, p.cpu().numpy()] = True
    keep = np.flatnonzero(scores >= cfg.score_threshold)
    if len(keep) == 0:
        return empty
    kept = keep[nms(masks[keep], scores[keep], cfg.nms_iou)]
    chosen = NPCSHead.select(out.npcs_all, out.classes[out.which]).cpu().numpy()
    which_np, point_np = out.which.cpu().numpy(), out.point_index.cpu().numpy()
    npcs = np.zeros((n, 3), np.float32)
    for k in kept[::-1].tolist():  # the higher-scored instance wins a shared point
        sel = which_np == k
        npcs[point_np[sel]] = chosen[sel]
    return ViewPrediction(sem_np, fg_np, masks[kept], classes[kept], scores[kept], npcs)


@torch.no_grad()
def predict_view(net: PerceptionNet, xyz: np.ndarray, rgb: np.ndarray, cfg: InferenceConfig,
                 device: str | torch.device = "cpu") -> ViewPrediction:
    """Instances of one view: xyz (N,3) unit-ball frame, rgb (N,3) in [0,1] (`pipeline.perception.inputs`)."""
    net.eval()
    return view_prediction(forward(net, single_view_batch(xyz, rgb, device), cfg.forward,
                                   views=cfg.test_time_views), cfg)


def fit_pose(npcs: np.ndarray, xyz: np.ndarray, part_class: int, center: np.ndarray, radius: float,
             cfg: InferenceConfig, seed: int) -> PartPose:
    """The pose of one instance from its points' predicted NPCS (n,3) and unit-ball coordinates xyz (n,3); center
    (3,) and radius (metres) undo the unit-ball normalisation. NPCS = Rᵀ(p − t₀)/s with t₀ the box centre and s its
    diagonal, so p = s R npcs + t₀: the box is centred at t₀ and spans the inliers' NPCS extent symmetrically,
    2·q(|npcs|) per axis times s, q the `extent_quantile` (1: the maximum; below 1 a few stray NPCS predictions
    cannot inflate the box). (The min-to-max extent would move the centre towards the visible side of a
    partially seen part; the symmetric one is exact as soon as each axis's visible points reach one face.)"""
    center = np.asarray(center, np.float64)
    nan3 = np.full(3, np.nan)
    fail = PartPose(np.full((3, 3), np.nan), nan3, nan3, float("nan"), np.zeros(len(npcs), bool), "", None, None,
                    ok=False)
    if len(npcs) < max(cfg.pose_min_points, 3):
        fail.reason = "too few points"
        return fail
    try:
        s, R, t0, inliers = ransac_similarity(npcs, xyz, cfg.inlier_threshold, cfg.ransac_iterations, seed)
    except ValueError as exc:
        fail.reason = str(exc)
        return fail
    # NPCS is centred on the box: its extent is symmetric about the origin
    half = np.quantile(np.abs(npcs[inliers]), cfg.extent_quantile, axis=0)
    size = 2.0 * s * half * radius
    t = t0 * radius + center
    if int(part_class) in cfg.face_classes:  # the camera is at the frame's origin
        q = np.asarray(npcs, np.float64)[inliers]

        def depth(R1: np.ndarray, k: int) -> float:  # the NPCS extent rule along column k of the turned frame
            return float(2.0 * s * np.quantile(np.abs(q @ (R.T @ R1[:, k])), cfg.extent_quantile) * radius)

        face = fit_face(np.asarray(xyz, np.float64) * radius + center, R, t, size, np.zeros(3), depth=depth)
        R, t, size = face.R, face.t, face.size
    jtype, axis, origin = joint_from_box(int(part_class), R, t, size)
    return PartPose(R, t, size, s * radius, inliers, jtype, axis, origin)


def instance_centres(masks: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(K,3) the mean of each instance's points: masks (K,N) bool over points (N,3) (NaN for an empty mask)."""
    m = np.asarray(masks, bool)
    counts = m.sum(1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (m.astype(np.float64) @ np.asarray(points, np.float64)) / counts


FIXED_HANDLES = (PART_NAMES.index("line_fixed_handle"), PART_NAMES.index("round_fixed_handle"))


def resolve_hinges(poses: Sequence[PartPose], classes: Sequence[int] | np.ndarray, centres: np.ndarray,
                   cfg: InferenceConfig) -> list[PartPose]:
    """A view's fitted poses (one per kept instance; classes (K,) their predicted classes, centres (K,3) the means
    of their observed points, the poses' frame) with each successful pose of a `cfg.hinge_classes` class turned
    about its normal so that its hinge lies opposite the fixed handles on it (`hinge_side.hinge_from_handle`; a
    handle by its points, whose own pose fit may fail on a few dozen of them), its joint recomputed; every other
    pose as it is."""
    if not cfg.hinge_classes:
        return list(poses)
    handles = [np.asarray(h, np.float64) for h, c in zip(centres, classes, strict=True) if int(c) in FIXED_HANDLES]
    out = list(poses)
    if not handles:
        return out
    for k, (p, c) in enumerate(zip(poses, classes, strict=True)):
        if not p.ok or int(c) not in cfg.hinge_classes:
            continue
        side = hinge_from_handle(p.R, p.t, p.size, handles)
        if side.changed:
            jtype, axis, origin = joint_from_box(int(c), side.R, p.t, side.size)
            out[k] = PartPose(side.R, p.t, side.size, p.scale, p.inliers, jtype, axis, origin)
    return out


def face_class_ids(names: Sequence[str], field: str = "pose_face_classes") -> list[int]:
    """Part class names (a profile's `pose_face_classes` or `pose_hinge_classes`, named by `field`) -> their ids;
    ValueError naming the classes for any other name."""
    out = []
    for n in names:
        if n not in PART_NAMES[1:]:
            raise ValueError(f"{field}: unknown part class {n!r}; "
                             f"the classes are {', '.join(PART_NAMES[1:])}")
        out.append(PART_NAMES.index(n))
    return out


INFERENCE_FIELDS = ("pose_inlier_threshold", "ransac_iterations", "pose_extent_quantile", "pose_face_classes",
                    "pose_hinge_classes", "test_time_views")
"""the profile fields `perception_args` reads: every stage that calls it lists them among its `PROFILE_FIELDS`"""


def perception_args(perception_path: str, meta: Mapping[str, Any], p: Profile) -> dict[str, Any]:
    """The arguments a per-item function of a trained network takes (`episode_item.run_candidate`,
    `evaluate_object.evaluate_object`): where its network is, the part of the store's meta that rebuilds it, and
    the profile `p`'s inference settings (the pose fit's, `pose_face_classes` by name passed on as ids, and the
    test-time views). The one place that reads them, so Evaluate and the episodes cannot disagree."""
    return {"perception_path": perception_path,
            "perception_meta": {k: meta[k] for k in ("feature_dim", "levels", "forward") if k in meta},
            "inlier_threshold": p.pose_inlier_threshold, "extent_quantile": p.pose_extent_quantile,
            "ransac_iterations": p.ransac_iterations, "face_classes": face_class_ids(p.pose_face_classes),
            "hinge_classes": face_class_ids(p.pose_hinge_classes, "pose_hinge_classes"),
            "test_time_views": int(p.test_time_views)}
