"""RunBenchmark: the root of the DAG (a whole-store stage, contract `schemas.stages.REPORT`). It grows with each
stage: every stage that exists is upstream of it."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.report.eval_tables import table1_markdown
from schemas import ReportMeta
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.evaluate import Evaluate
from tasks.generate import GenerateImages
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.train_perception import TrainPerception
from tasks.train_teacher import TrainTeacher2D

METHOD_RUNS: dict[str, dict[str, Any]] = {"baseline": {"method": "baseline"}, "disco_no_distill": {"method": "disco", "distill_weight": 0.0},
               "disco": {"method": "disco"}}
"""the trained rows of Table 1: name -> TrainPerception parameters (feature dimension: its default)"""

log = logging.getLogger(__name__)
METHOD_LABELS = {"baseline": "baseline (GAPartNet)", "disco_no_distill": "disco, no distillation (w = 0)",
                 "disco": "disco"}


def evaluation_row(name: str, store: Store) -> dict[str, Any]:
    """One Table 1 line from an `evaluate` store's summary rows."""
    cols = {k: np.asarray(store.read(k)) for k in ("split", "feature_dim", "mAP", "AP50", "mIoU", "mAP_ci",
                                                   "n_ap_classes")}
    row: dict[str, Any] = {"method": METHOD_LABELS.get(name, name), "feature_dim": int(cols["feature_dim"][0])}
    for i, s in enumerate(str(x) for x in cols["split"]):
        row[s] = {k: float(cols[k][i]) for k in ("mAP", "AP50", "mIoU")}
        row[s]["mAP_ci"] = [float(x) for x in cols["mAP_ci"][i]]
        row[s]["n_ap_classes"] = int(cols["n_ap_classes"][i])
    return row


class RunBenchmark(StageTask):
    """Runs the whole pipeline for the profile and writes a `report` store summarising every upstream store: one
    row per upstream stage (`stage`, `fingerprint`, `objects`, `skipped`), the summary as JSON in its attributes."""

    STAGE = "report"
    SEEDED = False

    def upstream(self) -> dict[str, StageTask]:
        # The evaluation and manipulation stages are added here as they land.
        return {"assets": self.assets(), "render": self.clone(Render), "points": self.clone(SamplePoints),
                "annotate": self.clone(Annotate), "generated": self.clone(GenerateImages),
                "teacher": self.clone(TrainTeacher2D),
                **{f"perception_{name}": self.clone(TrainPerception, **params) for name, params in METHOD_RUNS.items()},
                **{f"evaluate_{name}": self.clone(Evaluate, **params) for name, params in METHOD_RUNS.items()}}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> ReportMeta:
        rows = [{"stage": n, "fingerprint": inputs[n].fingerprint, "objects": inputs[n].meta.n_objects,
                 "skipped": len(inputs[n].meta.skipped)} for n in sorted(inputs)]
        for name in ("stage", "fingerprint", "objects", "skipped"):
            writer.write(name, [r[name] for r in rows], dims=("stage",))
        keys = ("val_miou", "epochs_run", "best_epoch", "seconds_per_epoch", "majority_miou")
        training = {n: {k: v for k, v in (inputs[n].stage_meta or {}).items() if k in keys} for n in sorted(inputs)
                    if n == "teacher" or n.startswith("perception_")}
        writer.attrs["summary"] = json.dumps(rows)
        writer.attrs["training"] = json.dumps(training)
        table1 = table1_markdown([evaluation_row(name, inputs[f"evaluate_{name}"]) for name in METHOD_RUNS])
        writer.attrs["table1"] = table1
        (writer.path / "table1.md").write_text(table1)
        log.info("report: Table 1\n%s", table1)
        for r in rows:
            log.info("report: %s", r)
        for n, t in training.items():
            log.info("report: %s %s", n, t)
        return ReportMeta(stages={n: inputs[n].fingerprint for n in inputs})
