"""The figure of one training run: loss terms and validation metrics per epoch (no I/O: returns the figure)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.assets.taxonomy import PART_NAMES

LOSS_KEYS = ("train_loss", "val_loss", "sem", "offset_l1", "offset_dir", "score", "npcs", "distill", "seg")
METRIC_KEYS = ("val_miou", "val_accuracy")


def training_figure(curves: Mapping[str, Sequence[float]], title: str, best_epoch: int,
                    chance_miou: float | None = None) -> Any:
    """Panels over epochs (1-based): the loss terms present in `curves` (total train and validation loss bold),
    the validation metrics with the chance-level mIoU as a dashed line, and, when `curves` holds them
    (`val_iou_<c>`), the part classes' validation IoU; the stored (best) epoch marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [int(e) + 1 for e in curves["epoch"]]
    per_class = [c for c in range(1, len(PART_NAMES)) if f"val_iou_{c}" in curves]
    fig, axes = plt.subplots(1, 3 if per_class else 2, figsize=(16.5 if per_class else 11, 4))
    ax_l, ax_m = axes[0], axes[1]
    for k in LOSS_KEYS:
        if k in curves and any(v != 0 for v in curves[k]):
            bold = k in ("train_loss", "val_loss")
            ax_l.plot(epochs, curves[k], marker="o", ms=3, lw=2.2 if bold else 1.0, label=k,
                      ls="-" if not k.startswith("val") else "--")
    ax_l.set_xlabel("epoch")
    ax_l.set_ylabel("loss")
    ax_l.legend(fontsize=7, ncol=2)
    for k in METRIC_KEYS:
        if k in curves:
            ax_m.plot(epochs, curves[k], marker="o", ms=3, label=k)
    if chance_miou is not None:
        ax_m.axhline(chance_miou, color="grey", ls=":", label="majority-class mIoU")
    ax_m.set_ylim(0, 1)
    ax_m.set_xlabel("epoch")
    ax_m.set_ylabel("validation")
    ax_m.legend(fontsize=7)
    if per_class:  # the part classes' validation IoU; a class the views do not hold (NaN) draws no line
        ax_c = axes[2]
        for c in per_class:
            if np.isfinite(curves[f"val_iou_{c}"]).any():
                ax_c.plot(epochs, curves[f"val_iou_{c}"], marker="o", ms=2, lw=1.2, label=PART_NAMES[c],
                          ls="-" if c <= 5 else "--")
        ax_c.set_ylim(0, 1)
        ax_c.set_xlabel("epoch")
        ax_c.set_ylabel("validation IoU per part class")
        ax_c.legend(fontsize=6, ncol=2)
    for ax in axes:
        ax.axvline(best_epoch + 1, color="k", alpha=0.3, lw=4, label="_stored")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}  (shaded: stored epoch {best_epoch + 1})")
    fig.tight_layout()
    return fig
