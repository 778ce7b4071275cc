"""Markdown tables of the evaluation (docs/conventions.md §9): the seed's Table 1 layout (segmentation per split,
this project's rows beside the published ones), AP per part class, and pose errors per part class."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.assets.taxonomy import PART_NAMES
from pipeline.evaluation.split_metrics import SplitMetrics, pose_accuracy

PUBLISHED_TABLE1 = (
    {"method": "DisCo (published)", "feature_dim": 32, "intra_test": (61.9, 74.0, 75.3),
     "outer_test": (30.6, 38.7, 35.1)},
    {"method": "DisCo (published)", "feature_dim": 64, "intra_test": (63.8, 75.3, 80.9),
     "outer_test": (30.1, 38.7, 33.7)},
)
"""the seed's Table 1 (percent): (mAP, AP50, mIoU) per split, real GAPartNet data, GPU training"""
SPLITS = ("intra_test", "outer_test")


def _pct(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{100 * x:.1f}"


def _ci(ci: Sequence[float] | np.ndarray) -> str:
    return "" if not np.all(np.isfinite(ci)) else f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def table1_markdown(rows: Sequence[Mapping[str, Any]], published: Sequence[Mapping[str, Any]] = PUBLISHED_TABLE1
                    ) -> str:
    """Table 1: one line per run, rows[i] with `method` (label), `feature_dim` and per split a mapping with `mAP`,
    `AP50`, `mIoU`, `mAP_ci`, `n_ap_classes` (fractions), then the published rows, marked as such."""
    head = ("| method | z | intra mAP | intra AP50 | intra mIoU | outer mAP | outer AP50 | outer mIoU |\n"
            "|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        cells = []
        for s in SPLITS:
            m = r[s]
            cells += [_pct(m["mAP"]) + _ci(m["mAP_ci"]), _pct(m["AP50"]), _pct(m["mIoU"])]
        lines.append(f"| {r['method']} | {r['feature_dim']} | " + " | ".join(cells) + " |")
    for p in published:
        cells = [f"{v:.1f}" for s in SPLITS for v in p[s]]
        lines.append(f"| *{p['method']}* | {p['feature_dim']} | " + " | ".join(cells) + " |")
    notes = []
    for r in rows:
        for s in SPLITS:
            n = r[s].get("n_ap_classes")
            if n is not None and n < 9:
                notes.append(f"{r['method']} {s}: mAP over the {n} part classes with ground truth there")
    text = head + "\n".join(lines) + "\n\nPercent; [a, b]: 95 % bootstrap interval of mAP over objects. Rows in " \
        "italics are the seed's published numbers (real GAPartNet objects, full-scale GPU training), not measured here."
    if notes:
        text += "\n" + "; ".join(sorted(set(notes))) + "."
    return text + "\n"


def ap_table_markdown(metrics: Mapping[str, SplitMetrics], title: str) -> str:
    """AP50 and mAP per part class and split ('–': no ground truth of the class in the split)."""
    lines = [f"### AP per part class: {title}\n", "| part class | " + " | ".join(
        f"{s} AP50 | {s} mAP" for s in metrics) + " |", "|---|" + "---|---|" * len(metrics)]
    for c in range(9):
        cells = []
        for m in metrics.values():
            cells += [_pct(m.ap[0, c]), _pct(float(np.mean(m.ap[:, c])))]
        lines.append(f"| {PART_NAMES[c + 1]} | " + " | ".join(cells) + " |")
    lines.append("| **mean** | " + " | ".join(f"{_pct(m.AP50)} | {_pct(m.mAP)}" for m in metrics.values()) + " |")
    lines.append("\nmIoU (10 semantic classes): " + ", ".join(
        f"{s} {_pct(m.mIoU)}{_ci(m.mIoU_ci)} over {m.n_iou_classes} classes" for s, m in metrics.items()))
    return "\n".join(lines) + "\n"


def pose_table_markdown(rows: Mapping[str, Sequence[Any] | np.ndarray], title: str) -> str:
    """Per part class and split, over the matched predictions (IoU > 0.5, same class): their number, the median
    rotation (°), translation (cm), relative scale error, mean 3D IoU, median joint-axis (°) and joint-origin (cm)
    errors, and the accuracy at 5°5cm and 10°10cm."""
    cls = np.asarray(rows["pred_class"], np.int64)
    split = np.array([str(s) for s in rows["pred_split"]], dtype=str)  # also a store's StringDType column
    matched = np.asarray(rows["pred_match"], np.int64) >= 0
    err = {k: np.asarray(rows[k], np.float64) for k in
           ("rot_err_deg", "trans_err_cm", "scale_err", "iou_3d", "axis_err_deg", "origin_err_cm")}
    lines = [f"### Pose per part class: {title}\n",
             "| split | part class | matched | rot ° (median) | trans cm | scale err | 3D IoU (mean) | axis ° | "
             "origin cm | 5°5cm | 10°10cm |", "|---|---|---|---|---|---|---|---|---|---|---|"]

    def med(x: np.ndarray, fmt: str = "{:.1f}") -> str:
        return fmt.format(np.nanmedian(x)) if np.isfinite(x).any() else "–"

    for s in SPLITS:
        for c in range(1, 10):
            m = matched & (cls == c) & (split == s)
            if not m.any():
                continue
            rot, tr = err["rot_err_deg"][m], err["trans_err_cm"][m]
            iou = err["iou_3d"][m]
            cells = [s, PART_NAMES[c], str(int(m.sum())), med(err["rot_err_deg"][m]), med(err["trans_err_cm"][m]),
                     med(err["scale_err"][m], "{:.2f}"),
                     f"{np.nanmean(iou):.2f}" if np.isfinite(iou).any() else "–",
                     med(err["axis_err_deg"][m]), med(err["origin_err_cm"][m]),
                     f"{100 * pose_accuracy(rot, tr, 5, 5):.0f} %", f"{100 * pose_accuracy(rot, tr, 10, 10):.0f} %"]
            lines.append("| " + " | ".join(cells) + " |")
    if len(lines) == 3:
        lines.append("| – | no prediction matched a ground-truth part | | | | | | | | | |")
    return "\n".join(lines) + "\n\n" + openable_line(cls, split, matched, err["rot_err_deg"], err["trans_err_cm"])


OPENABLE = ("hinge_door", "slider_drawer")
"""the part classes Table 2's door and drawer tasks open"""


def openable_line(cls: np.ndarray, split: np.ndarray, matched: np.ndarray, rot_deg: np.ndarray,
                  trans_cm: np.ndarray) -> str:
    """One sentence over the matched doors and drawers of both test splits: how many are within 10°10cm (a NaN
    error, a failed fit, is a miss), and how many of them are drawers. Arrays (P,) over the predictions: class
    1-9, split, matched, rotation error (°), translation error (cm)."""
    door, drawer = (PART_NAMES.index(n) for n in OPENABLE)
    m = matched & np.isin(cls, (door, drawer)) & np.isin(split, SPLITS)
    n, drawers = int(m.sum()), int((m & (cls == drawer)).sum())
    if n == 0:
        return "Doors and drawers, both test splits: none matched.\n"
    ok = round(pose_accuracy(rot_deg[m], trans_cm[m], 10, 10) * n)
    return (f"Doors and drawers, both test splits: {ok} of {n} matched within 10°10cm ({100 * ok / n:.0f} %); "
            f"{drawers} of the {n} are drawers.\n")
