"""Metrics of one evaluation split (docs/conventions.md §9): AP per class and threshold, mAP, AP50 and mIoU, each
with a 95 % bootstrap interval over objects (views of a resampled object come along together), and the pose
accuracies of the matched instances."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.evaluation.evaluate_views import ViewResult
from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, ViewRecord, ap_from_records
from pipeline.perception.metrics import class_iou


@dataclass
class SplitMetrics:
    """mAP, AP50, mIoU (fractions) with intervals (2,), AP (T,9), class IoU (10,), the counts of classes averaged,
    and the pose accuracies at 5°5cm and 10°10cm over matched instances (NaN when none)."""

    mAP: float
    AP50: float
    mIoU: float
    mAP_ci: np.ndarray
    AP50_ci: np.ndarray
    mIoU_ci: np.ndarray
    ap: np.ndarray
    class_iou: np.ndarray
    n_ap_classes: int
    n_iou_classes: int
    n_views: int
    n_objects: int
    n_matched: int
    acc_5_5: float
    acc_10_10: float


def pose_accuracy(rot_deg: np.ndarray, trans_cm: np.ndarray, deg: float, cm: float) -> float:
    """The fraction of matched instances (rot_deg, trans_cm (M,)) within both bounds; a failed fit (NaN) counts
    as a miss; NaN when there are none."""
    if len(rot_deg) == 0:
        return float("nan")
    return float(np.mean((np.nan_to_num(rot_deg, nan=np.inf) <= deg) & (np.nan_to_num(trans_cm, nan=np.inf) <= cm)))


def bootstrap_interval(groups: np.ndarray, statistic: Callable[[np.ndarray], Sequence[float]], samples: int,
                       seed: int, level: float = 0.95) -> np.ndarray:
    """(S,2) the central `level` percentile interval of each of the S values `statistic` returns, over `samples`
    resamplings of the groups with replacement (the statistic gets the member indices of the drawn groups, repeats
    included). groups (V,) the group of each member. NaN values are ignored; NaN rows where every value is NaN."""
    groups = np.asarray(groups)
    uniq = np.unique(groups)
    if len(uniq) == 0 or samples < 1:
        return np.full((len(statistic(np.arange(len(groups)))), 2), np.nan)
    members = [np.flatnonzero(groups == g) for g in uniq]
    rng = np.random.default_rng(seed)
    values = np.asarray([statistic(np.concatenate([members[i] for i in rng.integers(0, len(uniq), len(uniq))]))
                         for _ in range(samples)], np.float64)
    width = values.shape[1]
    tail = 100 * (1 - level) / 2
    out = np.full((width, 2), np.nan)
    for j in range(width):
        if np.isfinite(values[:, j]).any():
            out[j] = np.nanpercentile(values[:, j], [tail, 100 - tail])
    return out


def split_metrics(results: Sequence[ViewResult], objects: np.ndarray, samples: int, seed: int) -> SplitMetrics:
    """Metrics of the evaluated views `results` of one split; objects (V,) the object of each (the bootstrap's
    groups): `record_metrics` of their records, confusions and matched pose errors."""
    rot = np.concatenate([r.errors["rot_err_deg"][r.match >= 0] for r in results]) if results else np.zeros(0)
    trans = np.concatenate([r.errors["trans_err_cm"][r.match >= 0] for r in results]) if results else np.zeros(0)
    conf = np.stack([r.confusion for r in results]) if results else np.zeros((0, 10, 10), np.int64)
    return record_metrics([r.record for r in results], conf, rot, trans, objects, samples, seed)


def record_metrics(records: Sequence[ViewRecord], confusions: np.ndarray, rot_deg: np.ndarray, trans_cm: np.ndarray,
                   objects: np.ndarray, samples: int, seed: int) -> SplitMetrics:
    """Metrics of one split from its views' AP records (V), semantic confusions (V,10,10) and the pose errors of its
    matched instances (M,) (degrees, cm; NaN: a failed fit); objects (V,) the object of each view (the bootstrap's
    groups). A split without views gets NaN metrics."""
    if not records:
        nan2 = np.full(2, np.nan)
        return SplitMetrics(float("nan"), float("nan"), float("nan"), nan2, nan2, nan2,
                            np.full((len(IOU_THRESHOLDS), 9), np.nan), np.full(10, np.nan), 0, 0, 0, 0, 0,
                            float("nan"), float("nan"))
    conf = np.asarray(confusions)
    if len(conf) != len(records) or len(objects) != len(records):
        raise ValueError(f"{len(records)} records, {len(conf)} confusions and {len(objects)} objects")

    def ap_of(idx: np.ndarray) -> dict[str, object]:
        return ap_from_records([records[i] for i in idx.tolist()])

    def miou_of(idx: np.ndarray) -> float:
        iou = class_iou(conf[idx].sum(0))
        return float(np.nanmean(iou)) if np.isfinite(iou).any() else float("nan")

    full = ap_of(np.arange(len(records)))
    iou = class_iou(conf.sum(0))

    def stats(idx: np.ndarray) -> tuple[float, float, float]:
        ap = ap_of(idx)
        return float(ap["mAP"]), float(ap["AP50"]), miou_of(idx)  # type: ignore[arg-type]

    ci = bootstrap_interval(objects, stats, samples, seed)
    return SplitMetrics(
        mAP=float(full["mAP"]), AP50=float(full["AP50"]),  # type: ignore[arg-type]
        mIoU=float(np.nanmean(iou)) if np.isfinite(iou).any() else float("nan"),
        mAP_ci=ci[0], AP50_ci=ci[1], mIoU_ci=ci[2],
        ap=np.asarray(full["ap"]), class_iou=iou, n_ap_classes=int(full["classes"]),  # type: ignore[call-overload]
        n_iou_classes=int(np.isfinite(iou).sum()), n_views=len(records), n_objects=len(np.unique(objects)),
        n_matched=len(rot_deg), acc_5_5=pose_accuracy(rot_deg, trans_cm, 5.0, 5.0),
        acc_10_10=pose_accuracy(rot_deg, trans_cm, 10.0, 10.0))
