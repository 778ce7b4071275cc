"""TrainTeacher2D: the 2D teacher E2D (contract `schemas.stages.TEACHER`, training in
`pipeline.perception.teacher_training`)."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import luigi

from pipeline.perception.teacher_training import TeacherConfig, train_teacher
from schemas import TeacherMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.generate import GenerateImages
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.training_stage import TrainingStage, device


class TrainTeacher2D(TrainingStage):
    """2D part segmentation of 224x224 crops of the train views' renders and generated images."""

    contract = stages.TEACHER
    PRIORITY = 30  # the distilled run waits for it
    PROFILE_FIELDS = ("val_fraction", "teacher_epochs", "teacher_batch_size", "teacher_width",
                      "teacher_learning_rate", "patience", "class_weight_power")
    backbone = luigi.Parameter(default="", description="optional checkpoint file on disk to start the encoder from "
                               "(a state dict; never downloaded)")

    def upstream(self) -> dict[str, StageTask]:
        return {"points": self.clone(SamplePoints), "annotate": self.clone(Annotate), "render": self.clone(Render),
                "generated": self.clone(GenerateImages)}

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.backbone:  # the file's content, not its name, decides the weights
            path = Path(str(self.backbone)).expanduser()
            if not path.is_file():
                raise FileNotFoundError(f"--backbone {path} does not exist (it is never downloaded)")
            params["backbone"] = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
        return params

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> TeacherMeta:
        reader, selection = self.views(inputs)
        p = self.prof
        cfg = TeacherConfig(epochs=p.teacher_epochs, batch_size=p.teacher_batch_size, patience=p.patience,
                            learning_rate=p.teacher_learning_rate, width=p.teacher_width, seed=self.seed,
                            class_weight_power=p.class_weight_power)
        result, teacher = train_teacher(reader, selection, cfg, self.checkpoint, device(),
                                        backbone=str(self.backbone) or None)
        self.write_run(writer, result, {"teacher": teacher}, f"TrainTeacher2D ({self.profile_name})")
        self._n_objects = len(selection.train) + len(selection.val)
        return TeacherMeta(**self.meta_fields(result, selection), width=p.teacher_width,
                           backbone=str(self.backbone))
