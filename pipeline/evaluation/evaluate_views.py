"""Evaluation of test views (docs/conventions.md §9): predictions of each view (`inference.predict_view`), a pose
per predicted instance (`inference.fit_pose`), each prediction matched to a ground-truth instance, and the pose
errors of the matched ones. Reads `EvalArrays` (the points and annotate stores' arrays, named in the task layer:
`tasks.evaluate.eval_arrays`); the ground truth is used only to score, after the predictions are made.

Matching for pose errors: a prediction is matched to the ground-truth instance of its view with the highest
point-set IoU, when that IoU exceeds 0.5 and the classes agree (the symmetry group that the rotation error
minimises over is the class's).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from models.perception_net import PerceptionNet
from pipeline.evaluation.inference import (
    InferenceConfig,
    PartPose,
    ViewPrediction,
    fit_pose,
    instance_centres,
    predict_view,
    resolve_hinges,
)
from pipeline.evaluation.instance_ap import ViewRecord, view_record
from pipeline.evaluation.pose_errors import axis_angle_error, box_iou_3d, line_distance, rotation_error
from pipeline.perception.clustering import mask_iou
from pipeline.perception.inputs import network_input
from pipeline.perception.metrics import confusion
from pipeline.perception.view_data import LabelArrays
from pipeline.seeding import derive_seed

log = logging.getLogger(__name__)
MATCH_IOU = 0.5
POSE_ERRORS = ("rot_err_deg", "trans_err_cm", "scale_err", "iou_3d", "axis_err_deg", "origin_err_cm")


@dataclass
class GroundTruth:
    """One view's ground-truth part instances: masks (G,N), classes (G,), R (G,3,3), t (G,3), size (G,3), joint
    type (G,), axis (G,3), origin (G,3), and their rows in the annotate store's instance table."""

    masks: np.ndarray
    classes: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: np.ndarray
    joint_type: np.ndarray
    axis: np.ndarray
    origin: np.ndarray
    rows: np.ndarray


@dataclass
class ViewResult:
    """Everything evaluated on one view."""

    view: int
    prediction: ViewPrediction
    poses: list[PartPose]
    match: np.ndarray
    """(K,) the matched ground-truth instance (index into the view's GroundTruth), -1 none"""
    match_iou: np.ndarray
    errors: dict[str, np.ndarray]
    """POSE_ERRORS -> (K,) per prediction, NaN when unmatched or undefined"""
    record: ViewRecord
    confusion: np.ndarray
    gt: GroundTruth
    """the view's ground-truth instances (scoring only)"""


@dataclass(frozen=True)
class TruthArrays(LabelArrays):
    """The annotate store's arrays the scoring reads: the labels, and per annotated instance R (3,3), t (3,),
    size (3,), joint type, axis and origin."""

    inst_R: np.ndarray | None = None
    inst_t: np.ndarray | None = None
    inst_size: np.ndarray | None = None
    inst_joint_type: np.ndarray | None = None
    inst_joint_axis: np.ndarray | None = None
    inst_joint_origin: np.ndarray | None = None


@dataclass(frozen=True)
class EvalArrays:
    """What evaluating views reads: the points' xyz (V,N,3) camera frame and rgb (V,N,3) uint8, centre (V,3) and
    radius (V,) of the unit ball, and the ground truth (scoring only); for the figures the points' pixels (V,N,2),
    their render rows (V,) and the render's intrinsics K (R,3,3)."""

    xyz: Any
    rgb: Any
    center: np.ndarray
    radius: np.ndarray
    truth: TruthArrays
    pixel: Any = None
    render_view: np.ndarray | None = None
    K: np.ndarray | None = None


class GroundTruthReader:
    """Per-view ground truth from `TruthArrays`."""

    def __init__(self, truth: TruthArrays) -> None:
        self.truth = truth
        order = truth.instance_order()
        self._rows, self._view = order, np.asarray(truth.inst_view)[order]

    def view(self, v: int) -> tuple[np.ndarray, GroundTruth]:
        """(sem (N,), the view's instances)."""
        t = self.truth
        sem = np.asarray(t.sem[v]).astype(np.int64)
        ins = np.asarray(t.ins[v]).astype(np.int64)
        s, e = np.searchsorted(self._view, [v, v + 1])
        rows = self._rows[s:e]
        index = np.asarray(t.inst_index)[rows]
        masks = np.stack([ins == i for i in index.tolist()]) if len(rows) else np.zeros((0, len(ins)), bool)
        return sem, GroundTruth(masks, np.asarray(t.inst_class)[rows].astype(np.int64), np.asarray(t.inst_R)[rows],
                                np.asarray(t.inst_t)[rows], np.asarray(t.inst_size)[rows],
                                np.asarray(t.inst_joint_type)[rows], np.asarray(t.inst_joint_axis)[rows],
                                np.asarray(t.inst_joint_origin)[rows], rows)


def pose_errors(pose: PartPose, gt: GroundTruth, g: int, part_class: int) -> dict[str, float]:
    """The pose errors of one fitted pose against ground-truth instance g (metres to cm; NaN where undefined:
    a failed fit, a fixed part's joint, a prismatic joint's origin)."""
    nan = float("nan")
    out = dict.fromkeys(POSE_ERRORS, nan)
    if not pose.ok:
        return out
    out["rot_err_deg"] = rotation_error(pose.R, gt.R[g], part_class)
    out["trans_err_cm"] = 100.0 * float(np.linalg.norm(pose.t - gt.t[g]))
    out["scale_err"] = float(np.mean(np.abs(pose.size - gt.size[g]) / np.maximum(gt.size[g], 1e-9)))
    out["iou_3d"] = box_iou_3d((pose.R, pose.t, pose.size), (gt.R[g], gt.t[g], gt.size[g]))
    if pose.joint_axis is not None and str(gt.joint_type[g]) != "fixed":
        out["axis_err_deg"] = axis_angle_error(pose.joint_axis, gt.axis[g])
        if pose.joint_type == "revolute" and pose.joint_origin is not None:
            out["origin_err_cm"] = 100.0 * line_distance(pose.joint_origin, pose.joint_axis, gt.origin[g], gt.axis[g])
    return out


Predictor = Callable[[np.ndarray, np.ndarray, int], ViewPrediction]
"""(xyz (N,3) unit ball, rgb (N,3) in [0,1], view) -> the view's predictions"""


def network_predictor(net: PerceptionNet, cfg: InferenceConfig, device: str | torch.device = "cpu") -> Predictor:
    """The trained network as a `Predictor` (`inference.predict_view`); it is given no label."""
    return lambda xyz, rgb, v: predict_view(net, xyz, rgb, cfg, device)


def oracle_predictor(arrays: TruthArrays) -> Predictor:
    """The ground truth dressed as predictions (score 1 per instance, its class, its NPCS): what a perfect network
    would output. For testing the evaluation path only."""
    truth = GroundTruthReader(arrays)

    def predict(xyz: np.ndarray, rgb: np.ndarray, v: int) -> ViewPrediction:
        sem, gt = truth.view(v)
        return ViewPrediction(sem, (sem > 0).astype(np.float32), gt.masks, gt.classes,
                              np.ones(len(gt.classes), np.float32), np.asarray(arrays.npcs[v], np.float32))

    return predict


def evaluate_views(net: PerceptionNet | Predictor, arrays: EvalArrays, views: Sequence[int],
                   cfg: InferenceConfig, seed: int, device: str | torch.device = "cpu", progress: bool = True,
                   ids: Sequence[int] | None = None) -> list[ViewResult]:
    """Evaluate views `views` (rows of `arrays`) with `net` (or any `Predictor`). `ids`: each view's row in the
    points store when `arrays` hold a subset of it (default: `views` themselves): the pose fit's seeds and
    `ViewResult.view` follow it, so a view evaluated alone or among all gets the same result."""
    predict = network_predictor(net, cfg, device) if isinstance(net, PerceptionNet) else net
    center, radius = np.asarray(arrays.center), np.asarray(arrays.radius)
    truth = GroundTruthReader(arrays.truth)
    views = list(views)
    ids = views if ids is None else list(ids)
    if len(ids) != len(views):
        raise ValueError(f"{len(views)} views but {len(ids)} ids")
    out = []
    for v, vid in tqdm(list(zip(views, ids, strict=True)), desc="evaluate", unit="view", disable=not progress,
                       dynamic_ncols=True):
        xyz, rgb = network_input(np.asarray(arrays.xyz[v]), np.asarray(arrays.rgb[v]), center[v],
                                 float(radius[v]))
        pred = predict(xyz, rgb, int(vid))
        poses = resolve_hinges([fit_pose(pred.npcs[m], xyz[m], int(c), center[v], float(radius[v]), cfg,
                                         derive_seed(seed, "evaluate", f"pose/{vid}/{k}"))
                                for k, (m, c) in enumerate(zip(pred.masks, pred.classes, strict=True))],
                               pred.classes, instance_centres(pred.masks, xyz * float(radius[v]) + center[v]),
                               cfg)
        sem, gt = truth.view(v)  # ground truth from here on: scoring only
        iou = mask_iou(pred.masks, gt.masks) if len(pred.masks) and len(gt.masks) else np.zeros(
            (len(pred.masks), len(gt.masks)))
        same = pred.classes[:, None] == gt.classes[None, :]
        cand = np.where(same, iou, -1.0)
        match = np.full(len(pred.masks), -1, np.int64)
        match_iou = np.zeros(len(pred.masks))
        if cand.size:
            best = cand.argmax(1)
            best_iou = cand[np.arange(len(best)), best]
            ok = best_iou > MATCH_IOU
            match[ok], match_iou[ok] = best[ok], best_iou[ok]
        errors = {k: np.full(len(pred.masks), np.nan) for k in POSE_ERRORS}
        for k in np.flatnonzero(match >= 0).tolist():
            for name, value in pose_errors(poses[k], gt, int(match[k]), int(pred.classes[k])).items():
                errors[name][k] = value
        out.append(ViewResult(int(vid), pred, poses, match, match_iou, errors,
                              view_record(pred.masks, pred.classes, pred.scores, gt.masks, gt.classes, int(vid)),
                              confusion(pred.sem, sem), gt))
    return out
