"""Training of the 2D teacher E2D (docs/conventions.md §10): 2D part segmentation of 224x224 crops around the
object, from the render and its generated variants (appearance diversity is what the teacher is for), supervised
at the 112x112 pixels that hold points with those points' semantic labels (0-9; pixels without a point are not
supervised), class-weighted like the 3D network (`class_balance`, `class_weight_power`), its head's bias starting at
the weighted prior.

Per epoch e: the train views in an order drawn from (seed, e); per view a colour source, a horizontal flip (p = 0.5)
and a brightness / contrast jitter drawn from (seed, e, view). Validation: the held-out views with render colours,
cross-entropy and pixel mIoU.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from models.encoder2d import Encoder2D
from pipeline.perception.class_balance import class_prior, class_weights, start_from_prior, weight_tensor
from pipeline.perception.fit import FitResult, fit
from pipeline.perception.metrics import confusion, mean_iou
from pipeline.perception.view_data import GRID_2D, ViewReader, ViewSelection
from pipeline.seeding import derive_seed, rng_for

SEED_STAGE = "teacher"


@dataclass(frozen=True)
class TeacherConfig:
    epochs: int = 1
    batch_size: int = 8
    patience: int = 10
    learning_rate: float = 1e-3
    width: int = 64
    seed: int = 0
    class_weight_power: float = 0.0


def crop_and_labels(reader: ViewReader, v: int, source: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The crop (3,224,224) of points view v in colour `source` and its label map (112,112) int64: each pixel
    that holds points gets the semantic class of one of them (the last), -1 elsewhere (not supervised)."""
    view = reader.view(v, source, with_crop=True)
    labels = np.full((GRID_2D, GRID_2D), -1, np.int64)
    labels[view.grid2[:, 0], view.grid2[:, 1]] = view.sem
    assert view.crop is not None
    return view.crop, torch.from_numpy(labels)


def _jitter(crop: torch.Tensor, labels: torch.Tensor, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    if rng.uniform() < 0.5:
        crop, labels = crop.flip(-1), labels.flip(-1)
    gain, shift = rng.uniform(0.8, 1.2), rng.uniform(-0.1, 0.1)
    return (crop * gain + shift).clamp(0.0, 1.0), labels


def train_teacher(reader: ViewReader, selection: ViewSelection, cfg: TeacherConfig, checkpoint: Path | None,
                  device: str | torch.device = "cpu", progress: bool = True,
                  backbone: str | None = None) -> tuple[FitResult, Encoder2D]:
    """Train (or resume) the teacher; returns the fit and the teacher holding its best epoch's weights.
    `backbone`: a checkpoint file on disk to start the encoder from (`Encoder2D.load_backbone`)."""
    if len(selection.train) == 0:
        raise ValueError("no training views: no `train` object has a view with a GAPart")
    torch.manual_seed(derive_seed(cfg.seed, SEED_STAGE, "init"))
    teacher = Encoder2D(width=cfg.width)
    if backbone:
        teacher.load_backbone(backbone)
    prior = class_prior(reader, selection.train)
    class_weight = weight_tensor(prior, cfg.class_weight_power, device)
    if checkpoint is None or not checkpoint.is_file():
        assert teacher.seg.bias is not None
        start_from_prior(teacher.seg.bias, prior * class_weights(prior, cfg.class_weight_power))
    teacher.to(device)
    optimizer = torch.optim.Adam(teacher.parameters(), lr=cfg.learning_rate)
    val_views = selection.val if len(selection.val) else selection.train

    def train_epoch(epoch: int) -> dict[str, float]:
        order = rng_for(cfg.seed, SEED_STAGE, f"order/{epoch}").permutation(selection.train)
        steps = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        total = 0.0
        bar = tqdm(steps, desc=f"teacher epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=False,
                   disable=not progress, dynamic_ncols=True)
        for k, vs in enumerate(bar):
            crops, labels = [], []
            for v in vs.tolist():
                rng = rng_for(cfg.seed, SEED_STAGE, f"{epoch}/{v}")
                c, lab = _jitter(*crop_and_labels(reader, v, int(rng.integers(reader.n_sources))), rng)
                crops.append(c)
                labels.append(lab)
            _, logits = teacher(torch.stack(crops).to(device))
            loss = F.cross_entropy(logits, torch.stack(labels).to(device), weight=class_weight, ignore_index=-1)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss)
            bar.set_postfix(seg=f"{total / (k + 1):.3f}")
        return {"train_loss": total / len(steps), "seg": total / len(steps)}

    def validate(epoch: int) -> dict[str, float]:
        total, conf = 0.0, np.zeros((10, 10), np.int64)
        steps = [val_views[i:i + cfg.batch_size] for i in range(0, len(val_views), cfg.batch_size)]
        for vs in steps:
            crops, labels = zip(*(crop_and_labels(reader, v, 0) for v in vs.tolist()), strict=True)
            lab = torch.stack(labels).to(device)
            _, logits = teacher(torch.stack(crops).to(device))
            total += float(F.cross_entropy(logits, lab, weight=class_weight, ignore_index=-1))
            m = lab >= 0
            conf += confusion(logits.argmax(1)[m].cpu().numpy(), lab[m].cpu().numpy())
        return {"val_loss": total / len(steps), "val_miou": mean_iou(conf),
                "val_accuracy": float(np.trace(conf) / max(conf.sum(), 1))}

    result = fit({"teacher": teacher}, optimizer, train_epoch, validate, cfg.epochs, cfg.patience, checkpoint,
                 name="TrainTeacher2D")
    teacher.load_state_dict(result.best_state["teacher"])
    return result, teacher.eval()
