"""One network evaluated on both test splits (docs/conventions.md §9): the views of each split, their evaluation
(`evaluate_views`), the split metrics with bootstrap intervals over objects, and what the evaluate store holds
beside the per-view table (`prediction_table`): one metrics row per split and the markdown tables and figures."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from models.perception_net import PerceptionNet
from pipeline.evaluation.evaluate_views import EvalArrays, ViewResult, evaluate_views
from pipeline.evaluation.inference import InferenceConfig
from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, N_PART_CLASSES
from pipeline.evaluation.prediction_table import prediction_table
from pipeline.evaluation.split_metrics import SplitMetrics, split_metrics
from pipeline.report.eval_tables import ap_table_markdown, pose_table_markdown
from pipeline.report.figures import figure_png
from pipeline.report.segmentation_figure import segmentation_figure
from pipeline.seeding import derive_seed

SPLITS = ("intra_test", "outer_test")


@dataclass
class SplitEvaluation:
    """Per split: the rows of the points store evaluated, their results and the split's metrics."""

    views: dict[str, np.ndarray]
    results: dict[str, list[ViewResult]]
    metrics: dict[str, SplitMetrics]


def evaluate_splits(net: PerceptionNet, arrays: EvalArrays, view_object: np.ndarray, object_ids: np.ndarray,
                    object_split: np.ndarray, cfg: InferenceConfig, seed: int, bootstrap_samples: int,
                    device: str | torch.device = "cpu") -> SplitEvaluation:
    """Evaluate every view of each split in `SPLITS`: view_object (V,) each points view's object (a row of
    object_ids / object_split, the render store's object table)."""
    views = {s: np.flatnonzero(object_split[view_object] == s) for s in SPLITS}
    results = {s: evaluate_views(net, arrays, v.tolist(), cfg, seed, device) for s, v in views.items()}
    metrics = {s: split_metrics(results[s], object_ids[view_object[views[s]]], bootstrap_samples,
                                derive_seed(seed, "evaluate", f"bootstrap/{s}")) for s in SPLITS}
    return SplitEvaluation(views, results, metrics)


def store_arrays(ev: SplitEvaluation, view_object: np.ndarray, object_ids: np.ndarray, object_split: np.ndarray,
                 n_points: int, method: str, feature_dim: int, distill_weight: float) -> dict[str, np.ndarray]:
    """Every array of the evaluate store by its contract name: the per-view and per-prediction table
    (`prediction_table`) and one metrics row per split."""
    flat = [r for s in SPLITS for r in ev.results[s]]
    out = prediction_table(flat, object_split[view_object], object_ids[view_object], n_points)
    ms = [ev.metrics[s] for s in SPLITS]
    out["ap_threshold"] = np.asarray(IOU_THRESHOLDS, np.float64)
    out["method"] = np.array([method] * len(ms), dtype=str)
    out["feature_dim"] = np.full(len(ms), int(feature_dim), np.int64)
    out["distill_weight"] = np.full(len(ms), float(distill_weight))
    out["split"] = np.array(SPLITS, dtype=str)
    for name in ("mAP", "AP50", "mIoU", "acc_5_5", "acc_10_10"):
        out[name] = np.array([getattr(m, name) for m in ms], np.float64)
    for name in ("mAP_ci", "AP50_ci", "mIoU_ci", "ap", "class_iou"):
        out[name] = np.stack([getattr(m, name) for m in ms])
    for name in ("n_ap_classes", "n_iou_classes", "n_views", "n_objects", "n_matched"):
        out[name] = np.array([getattr(m, name) for m in ms], np.int64)
    assert out["ap"].shape == (len(ms), len(IOU_THRESHOLDS), N_PART_CLASSES)
    return out


def store_files(ev: SplitEvaluation, table: Mapping[str, Any], arrays: EvalArrays, title: str) -> dict[str, bytes]:
    """The files beside the arrays: `ap_per_class.md`, `pose.md` and `segmentation_<split>.png` (4 sample views
    of each split that has any)."""
    files = {"ap_per_class.md": ap_table_markdown(ev.metrics, title).encode(),
             "pose.md": pose_table_markdown(table, title).encode()}
    for s in SPLITS:
        if ev.results[s]:
            files[f"segmentation_{s}.png"] = figure_png(segmentation_figure(ev.results[s], arrays, f"{title}: {s}",
                                                                            n_views=4), dpi=80)
    return files
