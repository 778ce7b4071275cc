"""The base of the training stages (TrainTeacher2D, TrainPerception): a whole-store stage on the contract pattern.

A training stage reads its views through `pipeline.perception.view_data`, trains with `pipeline.perception.fit`
(checkpoint `checkpoint.pt` after every epoch in the stage's work area, so a killed run resumes to the same
weights), and writes into its store every contract array (one value per epoch run), the best epoch's weights as
`weights/<module>/<parameter>` arrays, and the figure `curves.png`. The work area goes once the store is
committed. CUDA is used when torch sees it, the CPU otherwise, with `training_threads()` torch threads; a training
run holds half the machine's units (luigi.cfg [resources]), so two runs train side by side.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from pipeline.perception.fit import FitResult
from pipeline.perception.stored_weights import read_state, weight_arrays
from pipeline.perception.view_data import ViewArrays, ViewReader, ViewSelection, generated_rows, select_views
from pipeline.report.figures import figure_png
from pipeline.report.training_figure import training_figure
from schemas import StageContract
from stores import Store, StoreWriter, layout
from stores.config import read_cfg
from tasks.base import StageTask

log = logging.getLogger(__name__)
FIGURE = "curves.png"


def device() -> str:
    """'cuda' where torch sees a GPU, else 'cpu'."""
    return "cuda" if torch.cuda.is_available() else "cpu"


def training_threads() -> int:
    """torch threads of a training run on the CPU: $DISCO_TRAIN_THREADS, else [training] threads of luigi.cfg
    (default 1; see there why)."""
    value = os.environ.get("DISCO_TRAIN_THREADS") or read_cfg("training", "threads", "1") or "1"
    n = int(value)
    if n < 1:
        raise ValueError(f"[training] threads must be >= 1, got {value!r}")
    return n


def use_training_threads() -> None:
    """On the CPU, set torch's thread count to `training_threads()` (training and evaluation stages, at their
    start)."""
    if device() == "cpu":
        torch.set_num_threads(training_threads())


def read_weights(store: Store, module: str) -> dict[str, torch.Tensor]:
    """The state dict of `module` stored under `weights/<module>/` of a training store."""
    return read_state(store.group, module, store.path)


def view_arrays(inputs: Mapping[str, Store]) -> ViewArrays:
    """The `ViewArrays` of the points, annotate and render stores in `inputs` (and generated, when there): the one
    place their array names are read for training. Per-view arrays stay lazy (zarr)."""
    p, a, r = inputs["points"], inputs["annotate"], inputs["render"]
    gen = inputs.get("generated")
    rows = None if gen is None else generated_rows(r.read("view_object"), r.read("object_id"),
                                                    [s.key for s in gen.meta.skipped], int(gen["rgb"].shape[0]))
    return ViewArrays(a["sem"], a["ins"], a["npcs"], a.read("inst_view"), a.read("inst_index"), a.read("inst_class"),
                      xyz=p["xyz"], rgb=p["rgb"], pixel=p["pixel"], center=p.read("center"),
                      radius=p.read("radius"), render_view=p.read("render_view"), render_rgb=r["rgb"],
                      generated_rgb=gen["rgb"] if gen is not None else None, generated_row=rows)


def fit_fields(result: FitResult, val_objects: Sequence[str]) -> dict[str, Any]:
    """The `schemas.stages.FitMeta` fields of a run."""
    seconds = result.curves.get("seconds", [0.0])
    return {"val_objects": list(val_objects), "epochs_run": result.epochs_run, "best_epoch": result.best_epoch,
            "stopped_early": result.stopped_early, "resumed_epochs": result.resumed_epochs, "device": device(),
            "seconds_per_epoch": float(np.mean(seconds)) if seconds else 0.0}


class TrainingStage(StageTask):
    """Base of a training stage: set `contract`; `build` calls `train` and `write_run`."""

    contract: ClassVar[StageContract]
    PROFILE_FIELDS: ClassVar[Sequence[str]] = ("val_fraction",)
    MACHINE_SHARE: ClassVar[float] = 0.5  # two training runs side by side (luigi.cfg [resources], [training])
    PRIORITY: ClassVar[int] = 20  # before evaluations and episodes: a free unit goes to the next training run

    def run(self) -> None:
        use_training_threads()
        super().run()

    @property
    def checkpoint(self) -> Path:
        return layout.work_path(self.root, self.STAGE, self.fingerprint) / "checkpoint.pt"

    def views(self, inputs: Mapping[str, Store]) -> tuple[ViewReader, ViewSelection]:
        """The reader over the upstream stores and the train / validation views (`select_views`)."""
        p, a, r = inputs["points"], inputs["annotate"], inputs["render"]
        selection = select_views(p.read("view_object"), a.read("view_has_part"), r.read("object_id"),
                                 r.read("split"), a.read("inst_view"), a.read("inst_class"), self.prof.val_fraction,
                                 self.seed)
        reader = ViewReader(view_arrays(inputs))
        log.info("%s: %d training views, %d validation views (objects %s), %d views without a GAPart left out; "
                 "device %s, %d torch threads", self.STAGE, len(selection.train), len(selection.val),
                 selection.val_objects, selection.n_without_part, device(), torch.get_num_threads())
        return reader, selection

    def write_run(self, writer: StoreWriter, result: FitResult, modules: Mapping[str, torch.nn.Module],
                  title: str, chance_miou: float | None = None) -> None:
        """Every contract array from the curves (or from the run's `extra`, e.g. the per-class IoU rows), the
        modules' (best) weights, the figure; the run's counts."""
        self.computed, self.reused = result.epochs_run - result.resumed_epochs, result.resumed_epochs
        for spec in self.contract.arrays:
            values = result.extra.get(spec.name, result.curves.get(spec.name, [0.0] * result.epochs_run))
            writer.write(spec.name, np.asarray(values, dtype=spec.dtype), dims=spec.dims)
        for name, arr in weight_arrays(modules).items():
            writer.write(name, arr, dims=tuple(f"d{i}" for i in range(arr.ndim)))
        fig = training_figure(result.curves, title, result.best_epoch, chance_miou)
        (writer.path / FIGURE).write_bytes(figure_png(fig, dpi=90))

    def meta_fields(self, result: FitResult, selection: ViewSelection) -> dict[str, Any]:
        return {**fit_fields(result, selection.val_objects), "n_train_views": len(selection.train),
                "n_val_views": len(selection.val), "val_miou": float(result.curves["val_miou"][result.best_epoch])}

    def after_commit(self) -> None:
        shutil.rmtree(self.checkpoint.parent, ignore_errors=True)
