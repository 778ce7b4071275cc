"""Per-point semantic metrics used while training (validation curves); the evaluation stage reports the same
mIoU definition."""

from __future__ import annotations

import numpy as np


def confusion(pred: np.ndarray, gt: np.ndarray, n_classes: int = 10) -> np.ndarray:
    """(C,C) int64 counts, row = ground truth, column = prediction, of labels pred and gt (N,) in 0..C-1."""
    pred, gt = np.asarray(pred, np.int64).ravel(), np.asarray(gt, np.int64).ravel()
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt must have the same shape, got {pred.shape} and {gt.shape}")
    return np.bincount(gt * n_classes + pred, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def class_iou(conf: np.ndarray) -> np.ndarray:
    """(C,) IoU = TP / (TP + FP + FN) per class of a confusion matrix; NaN for a class absent from the ground
    truth (left out of the mean)."""
    tp = np.diag(conf).astype(np.float64)
    gt, pred = conf.sum(1), conf.sum(0)
    return np.where(gt > 0, tp / np.maximum(gt + pred - tp, 1), np.nan)


def mean_iou(conf: np.ndarray) -> float:
    """Mean IoU over the classes present in the ground truth (NaN when there is none)."""
    iou = class_iou(conf)
    return float(np.nanmean(iou)) if np.isfinite(iou).any() else float("nan")


def majority_miou(gt: np.ndarray, n_classes: int = 10) -> float:
    """mIoU of predicting the most frequent ground-truth class everywhere (the chance level training must beat)."""
    gt = np.asarray(gt, np.int64).ravel()
    majority = int(np.bincount(gt, minlength=n_classes).argmax())
    return mean_iou(confusion(np.full_like(gt, majority), gt, n_classes))
