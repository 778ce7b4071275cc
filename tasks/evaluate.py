"""Evaluate: part segmentation and pose of one method's network on the test views, from predictions only (contract
`schemas.stages.EVALUATE`): one item per test object (`pipeline.evaluation.evaluate_object`), then the metrics,
tables and figures from the assembled arrays (`pipeline.evaluation.evaluate_splits`).

    luigi --module tasks Evaluate --method baseline
    luigi --module tasks Evaluate --method disco --feature-dim 32 --distill-weight 0 --assets-root /data/gapartnet
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import luigi
import numpy as np

from pipeline.evaluation import evaluate_splits as ev
from pipeline.evaluation.evaluate_object import INSTANCE_FIELDS, evaluate_object
from pipeline.evaluation.evaluate_views import EvalArrays, TruthArrays
from pipeline.evaluation.inference import INFERENCE_FIELDS, perception_args
from pipeline.evaluation.prediction_table import PREDICTION_COLUMNS
from pipeline.perception.perception_training import METHODS, distill_weight_of
from schemas import EvaluateMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.distill_weight import DistillWeighted
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.runner import Item, PerItemStage, written
from tasks.train_perception import TrainPerception
from tasks.training_stage import device

PER_POINT = ("pred_sem", "pred_fg", "pred_ins", "pred_npcs")  # left in the store, read a view at a time
READS = (("points", "xyz"), ("points", "rgb"), ("annotate", "sem"), ("annotate", "ins"), ("annotate", "npcs"))


def eval_arrays(inputs: Mapping[str, Store]) -> EvalArrays:
    """The `EvalArrays` of the points, annotate and render stores: the one place evaluation reads their array
    names. Per-view arrays stay lazy (zarr)."""
    p, a, r = inputs["points"], inputs["annotate"], inputs["render"]
    truth = TruthArrays(a["sem"], a["ins"], a["npcs"], *(a.read(n) for n in INSTANCE_FIELDS))
    return EvalArrays(p["xyz"], p["rgb"], p.read("center"), p.read("radius"), truth, p["pixel"],
                      p.read("render_view"), r.read("K"))


class Evaluate(DistillWeighted, PerItemStage):
    """Segmentation AP / mIoU and pose errors of one TrainPerception store on both test splits."""

    contract = stages.EVALUATE
    function = evaluate_object
    IN_PROCESS = True  # its items here: single-threaded numpy / torch work on half the machine (MACHINE_SHARE)
    PROFILE_FIELDS = (*INFERENCE_FIELDS, "bootstrap_samples")
    MACHINE_SHARE = 0.5  # two evaluations side by side, like training runs
    PRIORITY = 10  # after the training runs, before the whole-machine episodes
    method = luigi.ChoiceParameter(choices=list(METHODS), default="baseline")
    feature_dim = luigi.IntParameter(default=16, description="z of the evaluated network (as TrainPerception)")

    def upstream(self) -> dict[str, StageTask]:
        return {"perception": self.clone(TrainPerception), "points": self.clone(SamplePoints),
                "annotate": self.clone(Annotate), "render": self.clone(Render)}

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.method == "baseline":  # as TrainPerception: the weight does not change a baseline
            params.pop("distill_weight", None)
        else:
            params["distill_weight"] = distill_weight_of(self.distill_weight, self.prof.distill_weight)
        return params

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p, points, render, perception = self.prof, inputs["points"], inputs["render"], inputs["perception"]
        common = {**perception_args(str(perception.path), perception.stage_meta or {}, p), "seed": self.seed,
                  "device": device()}
        pts = {k: np.asarray(points.read(k)) for k in ("view_object", "center", "radius")}
        objects = ev.object_items(pts["view_object"], np.asarray(render.read("object_id")),
                                  np.asarray(render.read("split")), pts["center"], pts["radius"],
                                  {k: np.asarray(inputs["annotate"].read(k)) for k in INSTANCE_FIELDS})
        return [Item(key, args={**args, **common}, reads={n: (stage, n, args["views"]) for stage, n in READS})
                for key, args in objects]

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> EvaluateMeta:
        table: dict[str, Any] = {k: written(writer, k) for k in (*ev.METRIC_INPUTS, *PREDICTION_COLUMNS)}
        ev.shift_rows(writer.group["pred_ins"], table)  # each item counted its predictions from 0
        table.update({k: writer.group[k] for k in PER_POINT})
        metrics = ev.table_metrics(table, self.seed, self.prof.bootstrap_samples)
        weight = float((inputs["perception"].stage_meta or {}).get("distill_weight", 0.0))
        for name, data in ev.summary_arrays(metrics, str(self.method), int(self.feature_dim), weight).items():
            writer.write(name, data, dims=self.contract.array(name).dims)
        for name, content in ev.store_files(metrics, table, eval_arrays(inputs), f"{self.method} z={self.feature_dim}").items():
            (writer.path / name).write_bytes(content)
        summary = ev.metrics_summary(metrics, f"evaluate {self.method}")
        return EvaluateMeta(
            method=str(self.method), feature_dim=int(self.feature_dim), distill_weight=weight,
            perception=inputs["perception"].fingerprint, splits=list(ev.SPLITS), n_views=summary["n_views"],
            n_predictions=len(table["pred_view"]), inlier_threshold=self.prof.pose_inlier_threshold,
            bootstrap_samples=self.prof.bootstrap_samples, classes_without_gt=summary["classes_without_gt"])
