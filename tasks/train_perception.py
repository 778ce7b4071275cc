"""TrainPerception: the 3D part perception network of one method (contract `schemas.stages.PERCEPTION`, training
in `pipeline.perception.perception_training`).

    luigi --module tasks TrainPerception --method baseline             # the GAPartNet row
    luigi --module tasks TrainPerception --method disco                # generated colours + L_2D-3D
    luigi --module tasks TrainPerception --method disco --distill-weight 0   # generated colours only
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import luigi

from models.encoder2d import Encoder2D
from pipeline.perception.forward import ForwardConfig
from pipeline.perception.perception_training import METHODS, PerceptionConfig, distill_weight_of, train_perception
from pipeline.perception.stored_weights import network_spec
from schemas import PerceptionMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.distill_weight import DistillWeighted
from tasks.generate import GenerateImages
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.train_teacher import TrainTeacher2D
from tasks.training_stage import TrainingStage, device, read_weights


class TrainPerception(DistillWeighted, TrainingStage):
    """Sparse UNet, point heads, ScoreNet and NPCS head, with distillation for `disco`."""

    contract = stages.PERCEPTION
    PROFILE_FIELDS = ("val_fraction", "epochs", "batch_size", "warmup_epochs", "patience", "learning_rate",
                      "voxel_size", "max_proposals", "distill_pixels", "class_weight_power", "unet_levels",
                      "proposal_cell", "cluster_radius", "sem_dice_weight", "weight_average", "fg_threshold")
    method = luigi.ChoiceParameter(choices=list(METHODS), default="baseline")
    feature_dim = luigi.IntParameter(default=16, description="z, the per-point feature dimension (Table 1: 16/32/64)")

    @property
    def weight(self) -> float:
        """The distillation weight this run trains with (`distill_weight_of`; 0 for the baseline)."""
        given = self.distill_weight
        return distill_weight_of(given, self.prof.distill_weight) if self.method == "disco" else 0.0

    @property
    def distills(self) -> bool:
        return self.weight > 0

    @property
    def priority(self) -> int:  # type: ignore[override]
        """Longest first: the distilled run (with the teacher, the longest chain), other perception runs, the rest."""
        return self.PRIORITY + (5 if self.distills else 2)

    def upstream(self) -> dict[str, StageTask]:
        up: dict[str, StageTask] = {"points": self.clone(SamplePoints), "annotate": self.clone(Annotate),
                                    "render": self.clone(Render)}
        if self.method == "disco":
            up["generated"] = self.clone(GenerateImages)
        if self.distills:
            up["teacher"] = self.clone(TrainTeacher2D)
        return up

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        params.pop("distill_weight", None)  # baseline never distils: the weight does not change it
        return params if self.method == "baseline" else {**params, "distill_weight": self.weight}

    def config(self) -> PerceptionConfig:
        p = self.prof
        if self.feature_dim < 1:
            raise ValueError(f"--feature-dim must be positive, got {self.feature_dim}")
        return PerceptionConfig(
            method=str(self.method), feature_dim=int(self.feature_dim), distill_weight=self.weight, epochs=p.epochs,
            batch_size=p.batch_size, warmup_epochs=p.warmup_epochs, patience=p.patience, weight_average=p.weight_average,
            learning_rate=p.learning_rate, levels=p.unet_levels, sem_dice_weight=p.sem_dice_weight,
            forward=ForwardConfig(voxel_size=p.voxel_size, radius=p.cluster_radius, max_proposals=p.max_proposals,
                                  proposal_cell=p.proposal_cell, fg_threshold=p.fg_threshold),
            distill_pixels=p.distill_pixels, class_weight_power=p.class_weight_power, seed=self.seed)

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> PerceptionMeta:
        cfg = self.config()
        reader, selection = self.views(inputs)
        teacher = None
        if "teacher" in inputs:
            t = inputs["teacher"]
            assert t.stage_meta is not None
            teacher = Encoder2D(width=int(t.stage_meta["width"]))
            teacher.load_state_dict(read_weights(t, "teacher"))
        result, modules = train_perception(reader, selection, cfg, self.checkpoint, teacher, device())
        chance = float(result.extra["majority_miou"])
        self.write_run(writer, result, modules, f"TrainPerception {cfg.method} z={cfg.feature_dim} "
                       f"w={cfg.distill_weight:g} ({self.profile_name})", chance)
        self._n_objects = len(selection.train) + len(selection.val)
        return PerceptionMeta(**self.meta_fields(result, selection), method=cfg.method,
                              distill_weight=cfg.distill_weight, majority_miou=chance,
                              **network_spec(modules["net"], cfg.forward),  # type: ignore[arg-type]
                              teacher=inputs["teacher"].fingerprint if "teacher" in inputs else "")
