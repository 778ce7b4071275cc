"""One network evaluated on both test splits (docs/conventions.md §9), in two halves that meet in the evaluate
store's arrays: per test object, its views' table (`object_table`: the predictions' table of `prediction_table`
and what the split metrics need of each view, its semantic confusion, its ground-truth counts and each
prediction's true positives), and over the whole table, the split metrics with bootstrap intervals over objects
(`table_metrics`), the summary rows (`summary_arrays`) and the markdown tables and figures (`store_files`). The
metrics read the table alone, so they are the same whether the objects were evaluated in one run or resumed."""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.evaluation.evaluate_views import EvalArrays, ViewResult
from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, N_PART_CLASSES, ViewRecord
from pipeline.evaluation.prediction_table import prediction_table
from pipeline.evaluation.split_metrics import SplitMetrics, record_metrics
from pipeline.report.eval_tables import ap_table_markdown, pose_table_markdown
from pipeline.report.figures import figure_png
from pipeline.report.segmentation_figure import segmentation_figure
from pipeline.seeding import derive_seed

log = logging.getLogger(__name__)
SPLITS = ("intra_test", "outer_test")
METRIC_INPUTS = ("view", "view_split", "view_object", "view_confusion", "view_gt_count", "pred_view", "pred_class",
                 "pred_score", "pred_tp", "pred_match", "rot_err_deg", "trans_err_cm")
"""the arrays of the evaluate store that `table_metrics` reads"""


def object_table(results: Sequence[ViewResult], split: str, object_id: str, n_points: int) -> dict[str, np.ndarray]:
    """The evaluate store's per-view and per-prediction arrays of one object's evaluated views (all of one split):
    `prediction_table` (its pred_ins counting from this object's first prediction) plus view_confusion (V,10,10),
    view_gt_count (V,10) and pred_tp (P,T)."""
    views = [r.view for r in results]
    out = prediction_table(results, {v: split for v in views}, {v: object_id for v in views}, n_points)
    out["view_confusion"] = np.stack([r.confusion for r in results]).astype(np.int64) if results else np.zeros(
        (0, 10, 10), np.int64)
    out["view_gt_count"] = np.stack([r.record.gt_per_class for r in results]).astype(np.int64) if results else \
        np.zeros((0, N_PART_CLASSES + 1), np.int64)
    tp = [r.record.tp.T for r in results]
    out["pred_tp"] = np.concatenate(tp).astype(bool) if tp else np.zeros((0, len(IOU_THRESHOLDS)), bool)
    return out


def prediction_offsets(view_object: np.ndarray, pred_view: np.ndarray, view: np.ndarray) -> np.ndarray:
    """(V,) per view row of an assembled evaluate table, the table row of its object's first prediction (0 for an
    object without any): what turns an item's pred_ins (counted from its own first prediction) into table rows.
    view_object (V,), view (V,) the view rows' object and points-store row; pred_view (P,) each prediction's."""
    row_of = {int(v): i for i, v in enumerate(view.tolist())}
    first: dict[str, int] = {}
    for k, v in enumerate(pred_view.tolist()):
        first.setdefault(str(view_object[row_of[int(v)]]), k)
    return np.array([first.get(str(o), 0) for o in view_object.tolist()], np.int64)


def object_items(view_object: np.ndarray, object_ids: np.ndarray, object_split: np.ndarray, center: np.ndarray,
                 radius: np.ndarray, instances: Mapping[str, np.ndarray]) -> list[tuple[str, dict[str, Any]]]:
    """Evaluate's items: per object of a split in `SPLITS` (in that order, then object order) with at least one
    view, its id and the `evaluate_object` arguments that come from the object table: views (rows of the points
    store), their centre / radius, split, object_id, its instances' `instances` fields and instance_rows.
    view_object (V,) each view's object, a row of object_ids / object_split; instances["inst_view"] (I,)."""
    out = []
    for s in SPLITS:
        for o in np.flatnonzero(object_split == s).tolist():
            v = np.flatnonzero(view_object == o)
            if len(v):
                rows = np.flatnonzero(np.isin(instances["inst_view"], v))
                out.append((str(object_ids[o]), {
                    "views": v.tolist(), "center": center[v], "radius": radius[v], "split": s,
                    "object_id": str(object_ids[o]), "instances": {k: a[rows] for k, a in instances.items()},
                    "instance_rows": rows}))
    if not out:
        raise ValueError(f"Evaluate: no view of an {' or '.join(SPLITS)} object to evaluate")
    return out


def shift_rows(pred_ins: Any, table: Mapping[str, np.ndarray]) -> None:
    """Turn an assembled pred_ins (V,N) (array-like, written in place one view at a time) from rows counted per
    item into rows of `table` (its view, view_object and pred_view): each view's non-negative entries plus its
    `prediction_offsets`."""
    offsets = prediction_offsets(table["view_object"], table["pred_view"], table["view"])
    for i, off in enumerate(offsets.tolist()):
        own = np.asarray(pred_ins[i])
        if off and (own >= 0).any():
            pred_ins[i] = np.where(own >= 0, own + off, -1).astype(np.int32)


def metrics_summary(metrics: Mapping[str, SplitMetrics], label: str) -> dict[str, Any]:
    """Per split, what the evaluate store's meta records: its views and the part classes without ground truth
    (left out of its mAP / AP50); one log line per split, starting with `label`."""
    for s, m in metrics.items():
        log.info("%s %s: mAP %.3f [%.3f, %.3f] AP50 %.3f mIoU %.3f (%d AP classes, %d views of %d objects); 5°5cm "
                 "%.3f, 10°10cm %.3f over %d matched", label, s, m.mAP, *m.mAP_ci, m.AP50, m.mIoU, m.n_ap_classes,
                 m.n_views, m.n_objects, m.acc_5_5, m.acc_10_10, m.n_matched)
    return {"n_views": {s: m.n_views for s, m in metrics.items()},
            "classes_without_gt": {s: [str(c + 1) for c in np.flatnonzero(np.isnan(m.ap[0]))]
                                   for s, m in metrics.items()}}


def view_records(table: Mapping[str, np.ndarray], rows: np.ndarray) -> list[ViewRecord]:
    """The AP records of view rows `rows` of an evaluate table: each view's predictions in table order."""
    pred_view = np.asarray(table["pred_view"])
    out = []
    for i in rows.tolist():
        k = np.flatnonzero(pred_view == int(table["view"][i]))
        out.append(ViewRecord(np.asarray(table["pred_class"])[k].astype(np.int64),
                              np.asarray(table["pred_score"])[k].astype(np.float64),
                              np.asarray(table["pred_tp"])[k].T.astype(bool),
                              np.asarray(table["view_gt_count"][i]).astype(np.int64), tuple(IOU_THRESHOLDS)))
    return out


def table_metrics(table: Mapping[str, np.ndarray], seed: int, bootstrap_samples: int) -> dict[str, SplitMetrics]:
    """Per split of `SPLITS`, the metrics of its views in an evaluate table (the arrays `METRIC_INPUTS`)."""
    out = {}
    view_split = np.asarray(table["view_split"])
    for s in SPLITS:
        rows = np.flatnonzero(view_split == s)
        in_split = np.isin(np.asarray(table["pred_view"]), np.asarray(table["view"])[rows])
        matched = in_split & (np.asarray(table["pred_match"]) >= 0)
        out[s] = record_metrics(view_records(table, rows), np.asarray(table["view_confusion"])[rows],
                                np.asarray(table["rot_err_deg"])[matched], np.asarray(table["trans_err_cm"])[matched],
                                np.asarray(table["view_object"])[rows], bootstrap_samples,
                                derive_seed(seed, "evaluate", f"bootstrap/{s}"))
    return out


def summary_arrays(metrics: Mapping[str, SplitMetrics], method: str, feature_dim: int, distill_weight: float
                   ) -> dict[str, np.ndarray]:
    """The evaluate store's summary arrays by contract name: one row per split of `SPLITS`, and ap_threshold."""
    ms = [metrics[s] for s in SPLITS]
    out: dict[str, np.ndarray] = {"ap_threshold": np.asarray(IOU_THRESHOLDS, np.float64),
                                  "method": np.array([method] * len(ms), dtype=str),
                                  "feature_dim": np.full(len(ms), int(feature_dim), np.int64),
                                  "distill_weight": np.full(len(ms), float(distill_weight)),
                                  "split": np.array(SPLITS, dtype=str)}
    for name in ("mAP", "AP50", "mIoU", "acc_5_5", "acc_10_10"):
        out[name] = np.array([getattr(m, name) for m in ms], np.float64)
    for name in ("mAP_ci", "AP50_ci", "mIoU_ci", "ap", "class_iou"):
        out[name] = np.stack([getattr(m, name) for m in ms])
    for name in ("n_ap_classes", "n_iou_classes", "n_views", "n_objects", "n_matched"):
        out[name] = np.array([getattr(m, name) for m in ms], np.int64)
    assert out["ap"].shape == (len(ms), len(IOU_THRESHOLDS), N_PART_CLASSES)
    return out


def store_files(metrics: Mapping[str, SplitMetrics], table: Mapping[str, Any], arrays: EvalArrays, title: str
                ) -> dict[str, bytes]:
    """The files beside the arrays: `ap_per_class.md`, `pose.md` and `segmentation_<split>.png` (4 sample views
    of each split that has any)."""
    files = {"ap_per_class.md": ap_table_markdown(metrics, title).encode(),
             "pose.md": pose_table_markdown(table, title).encode()}
    view_split = np.asarray(table["view_split"])
    for s in SPLITS:
        rows = np.flatnonzero(view_split == s)
        if len(rows):
            files[f"segmentation_{s}.png"] = figure_png(segmentation_figure(table, rows, arrays, f"{title}: {s}",
                                                                            n_views=4), dpi=80)
    return files
