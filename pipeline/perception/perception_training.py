"""Training of the 3D part perception network (docs/conventions.md §10): the methods `baseline` (render colours, no
distillation) and `disco` (each view's colours drawn per epoch from the render and its generated, pixel-aligned
variants, plus `distill_weight` · L_2D-3D from the frozen 2D teacher).

Per epoch e: the train views in an order drawn from (seed, e); per view a colour source and augmentations drawn
from (seed, e, view); Adam on the sum of the loss terms (ScoreNet and the NPCS head from epoch `warmup_epochs`),
its rate on a cosine from `learning_rate` to a tenth of it over the epoch limit (`learning_rate`); with
`weight_average` > 0, a moving average of the weights from the first tracked epoch on (`weight_average.py`) is
what validation reads and what the run keeps. Validation: the held-out views with render colours, no
augmentation, the same task terms (no distillation), and the semantic mIoU of the labels inference gives (the
calibrated foreground rule), all from one forward pass per view.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from models.encoder2d import DomainAdaptor, Encoder2D, SemanticAdaptor
from models.perception_net import PerceptionNet
from pipeline.perception.batch_losses import output_losses
from pipeline.perception.class_balance import class_prior, class_weights, start_from_prior, weight_tensor
from pipeline.perception.distill import TeacherCache, distill_term
from pipeline.perception.fit import FitResult, fit
from pipeline.perception.forward import ForwardConfig, forward
from pipeline.perception.inputs import sample_augmentation
from pipeline.perception.metrics import class_iou, confusion, majority_miou, mean_iou
from pipeline.perception.view_data import View, ViewReader, ViewSelection, augmented, collate
from pipeline.perception.weight_average import start_average, update_average
from pipeline.seeding import derive_seed, rng_for

log = logging.getLogger(__name__)
METHODS = ("baseline", "disco")
TASK_TERMS = ("sem", "offset_l1", "offset_dir", "score", "npcs")
SEED_STAGE = "perception"
"""the seed namespace: the same for every method, so methods see the same views in the same order and start from
the same weights"""


@dataclass(frozen=True)
class PerceptionConfig:
    """Everything a run of `train_perception` depends on besides its data."""

    method: str = "baseline"
    feature_dim: int = 16
    distill_weight: float = 1.0
    epochs: int = 1
    batch_size: int = 4
    warmup_epochs: int = 0
    patience: int = 10
    learning_rate: float = 1e-3
    forward: ForwardConfig = field(default_factory=lambda: ForwardConfig(max_proposals=64))
    """the forward path (voxel size, clustering, foreground rule, proposals per batch), shared with inference"""
    levels: int = 7
    """depth of the sparse UNet"""
    distill_pixels: int = 1024
    seed: int = 0
    class_weight_power: float = 0.0
    sem_dice_weight: float = 0.0
    """weight of the semantic head's soft Dice loss in the sem term (`losses.dice_loss`; 0: cross-entropy alone)"""
    weight_average: float = 0.0
    """decay per optimisation step of the moving average of the weights that the run keeps and validates from the
    first tracked epoch on (`weight_average`; 0: the trained weights themselves)"""
    teacher_cache_mb: int = 4096
    """memory for the frozen teacher's features (`distill.TeacherCache`); a bigger cache changes no value, only
    how often the teacher runs"""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; choose one of {METHODS}")
        if self.distill_weight < 0:
            raise ValueError(f"distill_weight must be >= 0, got {self.distill_weight}")
        if not 0.0 <= self.weight_average < 1.0:
            raise ValueError(f"weight_average must be in [0, 1), got {self.weight_average}")

    @property
    def distills(self) -> bool:
        return self.method == "disco" and self.distill_weight > 0


def build_modules(cfg: PerceptionConfig, teacher_dim: int = 512) -> dict[str, torch.nn.Module]:
    """The trained modules, initialised from (seed, 'perception/init'): the network, and for distillation the
    domain and semantic adaptors."""
    torch.manual_seed(derive_seed(cfg.seed, SEED_STAGE, "init"))
    modules: dict[str, torch.nn.Module] = {"net": PerceptionNet(cfg.feature_dim, cfg.levels)}
    if cfg.distills:
        modules["domain"] = DomainAdaptor(teacher_dim, cfg.feature_dim)
        modules["semantic"] = SemanticAdaptor(cfg.feature_dim)
    return modules


def _epoch_views(reader: ViewReader, cfg: PerceptionConfig, views: np.ndarray, epoch: int,
                 cache: TeacherCache | None = None) -> tuple[list[View], list[int]]:
    """The batch's views, augmented, and their colour sources, drawn from (seed, epoch, view). A view is read with
    its crop only when the teacher's features of it are not cached yet."""
    out, sources = [], []
    for v in views.tolist():
        rng = rng_for(cfg.seed, SEED_STAGE, f"{epoch}/{v}")
        source = int(rng.integers(reader.n_sources)) if cfg.method == "disco" else 0
        with_crop = cache is not None and not cache.has(v, source)
        out.append(augmented(reader.view(v, source, with_crop=with_crop), sample_augmentation(rng), rng))
        sources.append(source)
    return out, sources


def train_perception(reader: ViewReader, selection: ViewSelection, cfg: PerceptionConfig, checkpoint: Path | None,
                     teacher: Encoder2D | None = None, device: str | torch.device = "cpu", progress: bool = True
                     ) -> tuple[FitResult, dict[str, torch.nn.Module]]:
    """Train (or resume) one method; returns the fit and the modules (holding the best epoch's weights)."""
    if cfg.distills and teacher is None:
        raise ValueError("disco with distill_weight > 0 needs the trained 2D teacher")
    if len(selection.train) == 0:
        raise ValueError("no training views: no `train` object has a view with a GAPart")
    modules = {k: m.to(device) for k, m in build_modules(cfg, teacher.out_dim if teacher else 512).items()}
    cache = None
    if teacher is not None and cfg.distills:
        cache = TeacherCache(teacher.to(device), cfg.teacher_cache_mb << 20, device)
    net = modules["net"]
    assert isinstance(net, PerceptionNet)
    prior = class_prior(reader, selection.train)
    class_weight = weight_tensor(prior, cfg.class_weight_power, device)
    net.heads.set_class_weight(class_weight)
    if checkpoint is None or not checkpoint.is_file():
        start_from_prior(net.heads.semantic.bias, prior * class_weights(prior, cfg.class_weight_power))
    params = [p for m in modules.values() for p in m.parameters()]
    optimizer = torch.optim.Adam(params, lr=cfg.learning_rate)
    tracked = min(cfg.warmup_epochs, cfg.epochs - 1)  # the first epoch whose weights can be kept (`fit`)
    if cfg.weight_average:  # a module of the run (checkpointed, resumed) that no optimiser steps
        modules["average"] = copy.deepcopy(net)
    terms_of = (*TASK_TERMS, "distill")

    def losses(views: list[View], sources: list[int], epoch: int, step: int, with_distill: bool
               ) -> dict[str, torch.Tensor]:
        x = collate(views, device)
        out = forward(net, x, cfg.forward, heads=epoch >= cfg.warmup_epochs)
        terms = output_losses(out, x, class_weight, cfg.sem_dice_weight)
        f = out.f
        if with_distill:
            g = torch.Generator().manual_seed(derive_seed(cfg.seed, SEED_STAGE, f"distill/{epoch}/{step}"))
            assert cache is not None
            targets = [cache.features(v, s) for v, s in zip(views, sources, strict=True)]
            terms["distill"] = distill_term(f, x.batch, views, targets, modules["domain"],  # type: ignore[arg-type]
                                            modules["semantic"], cfg.distill_pixels, g)  # type: ignore[arg-type]
        return terms

    def train_epoch(epoch: int) -> dict[str, float]:
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(cfg, epoch)
        order = rng_for(cfg.seed, SEED_STAGE, f"order/{epoch}").permutation(selection.train)
        steps = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        sums = dict.fromkeys(("train_loss", *terms_of), 0.0)
        bar = tqdm(steps, desc=f"{cfg.method} epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=False,
                   disable=not progress, dynamic_ncols=True)
        for k, batch_views in enumerate(bar):
            terms = losses(*_epoch_views(reader, cfg, batch_views, epoch, cache), epoch, k, cfg.distills)
            total = total_loss(terms, cfg.distill_weight)
            optimizer.zero_grad(set_to_none=True)
            total.backward()  # type: ignore[union-attr]
            optimizer.step()
            if cfg.weight_average and epoch >= tracked:
                average = modules["average"]
                if epoch == tracked and k == 0:
                    start_average(average, net)
                else:
                    update_average(average, net, cfg.weight_average)
            sums["train_loss"] += float(total.detach())  # type: ignore[union-attr]
            for t in terms_of:
                sums[t] += float(terms[t].detach()) if t in terms else 0.0
            bar.set_postfix({t: f"{sums[t] / (k + 1):.3f}" for t in ("train_loss", "sem", "distill")})
        return {t: s / len(steps) for t, s in sums.items()}

    def validate(epoch: int) -> dict[str, float]:
        kept = modules["average"] if cfg.weight_average and epoch >= tracked else net
        assert isinstance(kept, PerceptionNet)
        return validation(reader, selection.val if len(selection.val) else selection.train, kept, cfg, epoch,
                          device, class_weight)

    result = fit(modules, optimizer, train_epoch, validate, cfg.epochs, cfg.patience, checkpoint,
                 track_from=cfg.warmup_epochs, name=f"TrainPerception[{cfg.method}]")
    for name, m in modules.items():
        m.load_state_dict(result.best_state[name])
    if cfg.weight_average:
        net.load_state_dict(result.best_state["average"])
        del modules["average"]
    result.extra["val_class_iou"] = class_iou_rows(result.curves)
    result.extra["majority_miou"] = majority_miou(np.concatenate(
        [reader.view(v).sem for v in (selection.val if len(selection.val) else selection.train).tolist()]))
    return result, modules


def total_loss(terms: dict[str, torch.Tensor], distill_weight: float) -> torch.Tensor:
    """The optimised loss: the task terms' sum plus `distill_weight` · the distillation term (when present)."""
    total = torch.stack([terms[t] for t in TASK_TERMS]).sum()
    return total + distill_weight * terms["distill"] if "distill" in terms else total


def learning_rate(cfg: PerceptionConfig, epoch: int) -> float:
    """The learning rate of `epoch` (0-based): cosine from `learning_rate` down to a tenth of it at the last epoch
    of the limit. A function of the epoch alone, so a resumed run sets the same rate."""
    progress = epoch / max(cfg.epochs - 1, 1)
    return cfg.learning_rate * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * progress)))


def validation(reader: ViewReader, views: np.ndarray, net: PerceptionNet, cfg: PerceptionConfig, epoch: int,
               device: str | torch.device = "cpu", class_weight: torch.Tensor | None = None) -> dict[str, float]:
    """Task loss terms (as `val_<term>`, their sum `val_loss`), semantic `val_miou` / `val_accuracy` and the IoU
    of each class c (`val_iou_<c>`, 0 others, 1-9 the part classes; NaN for a class the views do not hold) of `net`
    on `views` (render colours, no augmentation), the labels those of the foreground rule."""
    sums = dict.fromkeys(TASK_TERMS, 0.0)
    conf = np.zeros((10, 10), np.int64)
    steps = [views[i:i + cfg.batch_size] for i in range(0, len(views), cfg.batch_size)]
    warm = epoch >= cfg.warmup_epochs
    for vs in steps:
        x = collate([reader.view(v) for v in vs.tolist()], device)
        passed = forward(net, x, cfg.forward, heads=warm)  # once per view: the losses and labels from one pass
        terms = output_losses(passed, x, class_weight, cfg.sem_dice_weight)
        for t in TASK_TERMS:
            sums[t] += float(terms[t])
        conf += confusion(passed.sem.cpu().numpy(), x.sem.cpu().numpy())
    out = {f"val_{t}": s / len(steps) for t, s in sums.items()}
    out["val_loss"] = sum(out.values())
    out["val_miou"] = mean_iou(conf)
    out["val_accuracy"] = float(np.trace(conf) / max(conf.sum(), 1))
    out.update({f"val_iou_{c}": float(iou) for c, iou in enumerate(class_iou(conf))})
    return out


def class_iou_rows(curves: dict[str, list[float]], n_classes: int = 10) -> list[list[float]]:
    """The per-class validation IoU curves `val_iou_<c>` (one value per epoch each) as rows (epochs, classes), the
    store's `val_class_iou`."""
    return [list(row) for row in zip(*(curves[f"val_iou_{c}"] for c in range(n_classes)), strict=True)]


def distill_weight_of(given: float | None, profile_weight: float) -> float:
    """`--distill-weight` as given, or, unset, the profile's `distill_weight` (`quick` 0.3, the seed's 1 elsewhere):
    the value a fingerprint and the training read, so that naming the profile's weight is the same run."""
    weight = float(profile_weight if given is None else given)
    if weight < 0:
        raise ValueError(f"--distill-weight must be >= 0, got {weight:g}")
    return weight
