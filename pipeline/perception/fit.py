"""The epoch loop of every training stage: early stopping, per-epoch checkpoints, resumption, curves.

`fit` calls `train_epoch(e)` and `validate(e)` for e = 0, 1, ... up to `epochs` and keeps a checkpoint after every
epoch (model and optimiser state, curves, early-stopping state), written atomically, so a run killed at any moment
resumes after its last finished epoch. Both callbacks must draw their randomness from (seed, epoch) alone, never
from a generator carried over from earlier epochs: then a resumed run computes exactly what an uninterrupted one
would (on the CPU, bit for bit).

Early stopping watches `val_loss` from epoch `track_from` on (the epoch the loss gets all its terms: ScoreNet and
the NPCS head switch on after their warm-up, which changes what the loss measures); the weights that the run
returns are those of its best tracked epoch, and it stops after `patience` tracked epochs without improvement.
"""

from __future__ import annotations

import copy
import logging
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

log = logging.getLogger(__name__)


@dataclass
class FitResult:
    """What a run produced: per-epoch curves (name -> one value per epoch run), the best epoch and its weights
    (module name -> state dict), how many epochs came from a checkpoint, and whether early stopping ended it."""

    curves: dict[str, list[float]]
    best_epoch: int
    best_state: dict[str, dict[str, torch.Tensor]]
    resumed_epochs: int = 0
    stopped_early: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def epochs_run(self) -> int:
        return len(self.curves.get("epoch", []))


def _states(modules: Mapping[str, nn.Module]) -> dict[str, dict[str, torch.Tensor]]:
    return {name: copy.deepcopy({k: v.detach().cpu() for k, v in m.state_dict().items()})
            for name, m in modules.items()}


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write `payload` with torch.save to a temporary beside `path`, flush it to disk, then rename it over `path`:
    a crash leaves either the old checkpoint or the new one, never a torn file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with tmp.open("wb") as f:
        torch.save(payload, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def fit(modules: Mapping[str, nn.Module], optimizer: torch.optim.Optimizer, train_epoch: Callable[[int], dict[str, float]],
        validate: Callable[[int], dict[str, float]], epochs: int, patience: int, checkpoint: Path | None,
        track_from: int = 0, name: str = "train") -> FitResult:
    """Train for up to `epochs` epochs (see the module docstring). `train_epoch(e)` trains one epoch and returns
    its mean loss terms (with `train_loss`, the total); `validate(e)` returns `val_loss` and any validation metrics.
    `checkpoint`: the file to keep (None: no checkpoint, no resumption)."""
    if epochs < 1 or patience < 1:
        raise ValueError(f"epochs and patience must be at least 1, got {epochs} and {patience}")
    track_from = min(track_from, epochs - 1)
    curves: dict[str, list[float]] = {}
    best_loss, best_epoch, bad, stopped = float("inf"), -1, 0, False
    best_state = _states(modules)
    start = 0
    if checkpoint is not None and checkpoint.is_file():
        state = torch.load(checkpoint, map_location="cpu", weights_only=False)
        for n, m in modules.items():
            m.load_state_dict(state["modules"][n])
        optimizer.load_state_dict(state["optimizer"])
        curves, best_loss, best_epoch = state["curves"], state["best_loss"], state["best_epoch"]
        bad, stopped, best_state, start = state["bad_epochs"], state["stopped"], state["best_state"], state["epoch"]
        log.info("%s: resuming from %s after epoch %d of %d", name, checkpoint, start, epochs)
    resumed = start
    for epoch in range(start, epochs):
        if stopped:
            break
        t0 = time.perf_counter()
        for m in modules.values():
            m.train()
        row = {"epoch": float(epoch), **train_epoch(epoch)}
        for m in modules.values():
            m.eval()
        with torch.no_grad():
            row.update(validate(epoch))
        row["seconds"] = time.perf_counter() - t0
        for k, v in row.items():
            curves.setdefault(k, []).append(float(v))
        if epoch >= track_from:
            if row["val_loss"] < best_loss:
                best_loss, best_epoch, bad, best_state = float(row["val_loss"]), epoch, 0, _states(modules)
            else:
                bad += 1
                stopped = bad >= patience
        log.info("%s: epoch %d/%d %s", name, epoch + 1, epochs,
                 " ".join(f"{k}={v:.4g}" for k, v in row.items() if k != "epoch"))
        if checkpoint is not None:
            save_checkpoint(checkpoint, {"epoch": epoch + 1, "modules": _states(modules),
                                         "optimizer": optimizer.state_dict(), "curves": curves,
                                         "best_loss": best_loss, "best_epoch": best_epoch, "bad_epochs": bad,
                                         "stopped": stopped, "best_state": best_state})
    if stopped:
        log.info("%s: early stopping after epoch %d (best epoch %d, val_loss %.4g)", name,
                 len(curves.get("epoch", [])), best_epoch + 1, best_loss)
    return FitResult(curves, best_epoch, best_state, resumed, stopped)
