"""The evaluate store's per-view and per-prediction arrays from evaluated views (`evaluate_views.ViewResult`),
named as the contract `schemas.stages.EVALUATE` names them (docs/conventions.md §9)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.evaluation.evaluate_views import POSE_ERRORS, ViewResult
from pipeline.geometry.boxes import box_corners

PREDICTION_COLUMNS = ("pred_view", "pred_split", "pred_class", "pred_score", "pred_n_points", "pred_pose_ok",
                      "pred_R", "pred_t", "pred_size", "pred_bbox", "pred_joint_type", "pred_joint_axis",
                      "pred_joint_origin", "pred_match", "pred_match_iou", *POSE_ERRORS)
_DTYPES = {"pred_view": np.int64, "pred_split": str, "pred_class": np.int8, "pred_score": np.float32,
           "pred_n_points": np.int32, "pred_pose_ok": bool, "pred_joint_type": str, "pred_match": np.int64}
_SHAPES = {"pred_R": (3, 3), "pred_bbox": (8, 3), "pred_t": (3,), "pred_size": (3,), "pred_joint_axis": (3,),
           "pred_joint_origin": (3,)}


def prediction_table(results: Sequence[ViewResult], view_split: Mapping[int, str] | np.ndarray,
                     view_object: Mapping[int, str] | np.ndarray, n_points: int) -> dict[str, np.ndarray]:
    """Per view (V = len(results)): view, view_split, view_object, pred_sem / pred_fg / pred_ins (V,N) (pred_ins:
    the prediction row owning each point, -1 none), pred_npcs (V,N,3); per prediction, `PREDICTION_COLUMNS` (its
    pose, box corners, joint, match (a row of the annotate instance table, -1 none) and pose errors). view_split and
    view_object map a points-store row to its split and object id."""
    cols: dict[str, list[Any]] = {k: [] for k in PREDICTION_COLUMNS}
    pred_ins = np.full((len(results), n_points), -1, np.int32)
    for i, r in enumerate(results):
        pr = r.prediction
        own = pr.point_instance()
        pred_ins[i] = np.where(own >= 0, own + len(cols["pred_view"]), -1)
        for k, pose in enumerate(r.poses):
            m = int(r.match[k])
            row = {"pred_view": r.view, "pred_split": str(view_split[r.view]), "pred_class": int(pr.classes[k]),
                   "pred_score": float(pr.scores[k]), "pred_n_points": int(pr.masks[k].sum()),
                   "pred_pose_ok": bool(pose.ok), "pred_R": pose.R, "pred_t": pose.t, "pred_size": pose.size,
                   "pred_bbox": box_corners(pose.R, pose.t, pose.size) if pose.ok else np.full((8, 3), np.nan),
                   "pred_joint_type": pose.joint_type,
                   "pred_joint_axis": pose.joint_axis if pose.joint_axis is not None else np.zeros(3),
                   "pred_joint_origin": pose.joint_origin if pose.joint_origin is not None else np.zeros(3),
                   "pred_match": int(r.gt.rows[m]) if m >= 0 else -1, "pred_match_iou": float(r.match_iou[k]),
                   **{e: float(r.errors[e][k]) for e in POSE_ERRORS}}
            for name, value in row.items():
                cols[name].append(value)
    out: dict[str, np.ndarray] = {}
    for name, values in cols.items():
        dtype = _DTYPES.get(name, np.float64)
        out[name] = np.asarray(values, dtype=dtype) if values else np.zeros((0, *_SHAPES.get(name, ())), dtype)
    out["view"] = np.array([r.view for r in results], np.int64)
    out["view_split"] = np.array([str(view_split[r.view]) for r in results], dtype=str)
    out["view_object"] = np.array([str(view_object[r.view]) for r in results], dtype=str)
    out["pred_sem"] = np.stack([r.prediction.sem for r in results]).astype(np.int8) if results else np.zeros(
        (0, n_points), np.int8)
    out["pred_fg"] = np.stack([r.prediction.fg_score for r in results]) if results else np.zeros(
        (0, n_points), np.float32)
    out["pred_ins"] = pred_ins
    out["pred_npcs"] = np.stack([r.prediction.npcs for r in results]) if results else np.zeros(
        (0, n_points, 3), np.float32)
    return out
