"""Part instance segmentation AP (docs/conventions.md §9): per-class average precision over a split's views at
point-set IoU thresholds, mAP and AP50, from predictions only.

Matching: per class, the predictions of every view in order of decreasing score (equal scores keep their input
order: view, then prediction index) each take the unmatched ground truth of the same class and view with the
highest IoU, a true positive when that IoU is strictly greater than the threshold. AP is the area under the
precision envelope (precision at recall r = the best precision at any recall ≥ r), with the precision-recall points
taken after each run of equal scores (a tie is one operating point). A class with ground truth but no prediction has
AP 0; a class without ground truth in the evaluated views has no AP (NaN) and is left out of the means.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.perception.clustering import mask_iou

N_PART_CLASSES = 9
IOU_THRESHOLDS = tuple(np.round(np.arange(0.50, 0.951, 0.05), 2).tolist())
"""0.50, 0.55, ..., 0.95"""


def average_precision(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> float:
    """AP of one class: scores (K,) and tp (K,) bool of its predictions in matching order, n_gt ground truths."""
    if n_gt == 0:
        return float("nan")
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores, np.float64), kind="stable")
    s, hit = np.asarray(scores, np.float64)[order], np.asarray(tp, bool)[order]
    ctp, cfp = np.cumsum(hit), np.cumsum(~hit)
    last = np.r_[s[1:] != s[:-1], True]  # the end of each run of equal scores
    recall = ctp[last] / n_gt
    precision = ctp[last] / (ctp[last] + cfp[last])
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    steps = np.diff(np.r_[0.0, recall])
    return float(np.sum(steps * envelope))


@dataclass(frozen=True)
class ViewRecord:
    """One view's predictions prepared for AP: their classes (P,) 1-9, scores (P,), tp (T,P) bool (true positive at
    each threshold of `thresholds`, matched within the view), and the view's ground-truth count per class (index 0
    unused). Matching stays within a view, so a view's true positives do not depend on the other views: the
    bootstrap reuses them."""

    classes: np.ndarray
    scores: np.ndarray
    tp: np.ndarray
    gt_per_class: np.ndarray
    thresholds: tuple[float, ...]


def match_view(iou: np.ndarray, pred_classes: np.ndarray, pred_scores: np.ndarray, gt_classes: np.ndarray,
               thresholds: Sequence[float]) -> np.ndarray:
    """(T,P) true positives of one view: per class, predictions in order of decreasing score (stable) each take the
    unmatched ground truth of the class with the highest IoU, when it is strictly greater than the threshold.
    iou (P,G) point-set IoU."""
    tp = np.zeros((len(thresholds), len(pred_classes)), bool)
    for c in np.unique(pred_classes).tolist():
        preds = np.flatnonzero(pred_classes == c)
        preds = preds[np.argsort(-pred_scores[preds], kind="stable")]
        gts = np.flatnonzero(gt_classes == c)
        if len(gts) == 0:
            continue
        sub = iou[np.ix_(preds, gts)]
        for i, thr in enumerate(thresholds):
            taken = np.zeros(len(gts), bool)
            for row, k in enumerate(preds.tolist()):
                free = np.where(taken, -1.0, sub[row])
                j = int(np.argmax(free))
                if free[j] > thr:
                    taken[j] = True
                    tp[i, k] = True
    return tp


def view_record(pred_masks: np.ndarray, pred_classes: np.ndarray, pred_scores: np.ndarray, gt_masks: np.ndarray,
                gt_classes: np.ndarray, view: int = 0, thresholds: Sequence[float] = IOU_THRESHOLDS) -> ViewRecord:
    """`ViewRecord` of one view (arguments as in `instance_ap`, for one view); raises ValueError on bad input."""
    pm, pc = np.asarray(pred_masks, bool), np.asarray(pred_classes, np.int64)
    ps, gm, gc = np.asarray(pred_scores, np.float64), np.asarray(gt_masks, bool), np.asarray(gt_classes, np.int64)
    if len(pc) != len(pm) or len(ps) != len(pm) or len(gc) != len(gm):
        raise ValueError(f"view {view}: masks, classes and scores disagree in length")
    if pm.size and gm.size and pm.shape[1] != gm.shape[1]:
        raise ValueError(f"view {view}: predicted and ground-truth masks cover different points")
    for arr, what in ((pc, "predicted"), (gc, "ground-truth")):
        if len(arr) and (arr.min() < 1 or arr.max() > N_PART_CLASSES):
            raise ValueError(f"view {view}: {what} classes must be part classes 1-{N_PART_CLASSES}")
    iou = mask_iou(pm, gm) if len(pm) and len(gm) else np.zeros((len(pm), len(gm)))
    thr = tuple(float(t) for t in thresholds)
    return ViewRecord(pc, ps, match_view(iou, pc, ps, gc, thr), np.bincount(gc, minlength=N_PART_CLASSES + 1), thr)


def ap_from_records(records: Sequence[ViewRecord]) -> dict[str, object]:
    """`instance_ap` of prepared views (a view may appear more than once: the bootstrap resamples them)."""
    if not records:
        raise ValueError("no views")
    thresholds = records[0].thresholds
    if any(r.thresholds != thresholds for r in records):
        raise ValueError("the views were prepared at different IoU thresholds")
    gt_count = np.sum([r.gt_per_class for r in records], axis=0)
    classes = np.concatenate([r.classes for r in records])
    scores = np.concatenate([r.scores for r in records])
    tp = np.concatenate([r.tp for r in records], axis=1)
    ap = np.full((len(thresholds), N_PART_CLASSES), np.nan)
    for c in range(1, N_PART_CLASSES + 1):
        if gt_count[c] == 0:
            continue
        m = classes == c
        for i in range(len(thresholds)):
            ap[i, c - 1] = average_precision(scores[m], tp[i, m], int(gt_count[c]))
    has = ~np.isnan(ap[0]) if len(thresholds) else np.zeros(N_PART_CLASSES, bool)
    m_ap = float(np.mean(ap[:, has])) if has.any() else float("nan")
    at50 = [i for i, t in enumerate(thresholds) if abs(t - 0.5) < 1e-9]
    ap50 = float(np.mean(ap[at50[0], has])) if at50 and has.any() else float("nan")
    return {"ap": ap, "mAP": m_ap, "AP50": ap50, "classes": int(has.sum())}


def instance_ap(pred_masks: Sequence[np.ndarray], pred_classes: Sequence[np.ndarray],
                pred_scores: Sequence[np.ndarray], gt_masks: Sequence[np.ndarray], gt_classes: Sequence[np.ndarray],
                iou_thresholds: Sequence[float] = IOU_THRESHOLDS) -> dict[str, object]:
    """AP per IoU threshold and part class over views. Each argument is a list over views: pred_masks (P,N) bool,
    pred_classes (P,) ints 1-9, pred_scores (P,) floats, gt_masks (G,N) bool, gt_classes (G,) ints 1-9 (N: the
    view's points). Returns {"ap": (T,9) float, NaN where a class has no ground truth in the views (column c is
    part class c + 1), "mAP": mean over the thresholds and the classes with ground truth (NaN if none), "AP50": the
    same at IoU 0.5 (NaN if 0.5 is not a threshold), "classes": the number of classes averaged}."""
    n = len(pred_masks)
    if not all(len(x) == n for x in (pred_classes, pred_scores, gt_masks, gt_classes)):
        raise ValueError("every argument must be a list over the same views")
    if n == 0:
        raise ValueError("no views")
    records = [view_record(pred_masks[v], pred_classes[v], pred_scores[v], gt_masks[v], gt_classes[v], v,
                           iou_thresholds) for v in range(n)]
    return ap_from_records(records)
