"""Evaluate: part segmentation and pose of one method's trained network on the `intra_test` and `outer_test` views,
from predictions only (contract `schemas.stages.EVALUATE`): one item per test object on the per-item runner
(`pipeline.evaluation.evaluate_object.evaluate_object`, resumable object by object), then the split metrics, the
summary rows, the tables and figures from the assembled arrays (`pipeline.evaluation.evaluate_splits`).

    luigi --module tasks Evaluate --method baseline
    luigi --module tasks Evaluate --method disco --distill-weight 0
    luigi --module tasks Evaluate --method disco --feature-dim 32 --assets-root /data/gapartnet
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import luigi
import numpy as np
import zarr

from pipeline.evaluation.evaluate_object import INSTANCE_FIELDS, evaluate_object
from pipeline.evaluation.evaluate_splits import SPLITS, prediction_offsets, store_files, summary_arrays, table_metrics
from pipeline.evaluation.evaluate_views import EvalArrays, TruthArrays
from pipeline.evaluation.prediction_table import PREDICTION_COLUMNS
from pipeline.perception.perception_training import METHODS
from schemas import EvaluateMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.runner import Item, PerItemStage, written
from tasks.train_perception import TrainPerception
from tasks.training_stage import device, use_training_threads

log = logging.getLogger(__name__)
PER_POINT = ("pred_sem", "pred_fg", "pred_ins", "pred_npcs")
"""the (view, point) arrays, left in the store (read a view at a time) when the summary is made"""


def eval_arrays(inputs: Mapping[str, Store]) -> EvalArrays:
    """The `EvalArrays` of the points, annotate and render stores: the one place evaluation reads their array
    names. Per-view arrays stay lazy (zarr)."""
    p, a, r = inputs["points"], inputs["annotate"], inputs["render"]
    truth = TruthArrays(a["sem"], a["ins"], a["npcs"], *(a.read(n) for n in INSTANCE_FIELDS))
    return EvalArrays(p["xyz"], p["rgb"], p.read("center"), p.read("radius"), truth, p["pixel"],
                      p.read("render_view"), r.read("K"))


class Evaluate(PerItemStage):
    """Segmentation AP / mIoU and pose errors of one TrainPerception store on both test splits."""

    contract = stages.EVALUATE
    function = evaluate_object
    IN_PROCESS = True  # single-threaded numpy / torch work on half the machine, beside a training run
    PROFILE_FIELDS = ("pose_inlier_threshold", "ransac_iterations", "bootstrap_samples", "pose_extent_quantile")
    MACHINE_SHARE = 0.5  # single-threaded numpy / torch work: two evaluations side by side, like training runs
    PRIORITY = 10  # after the training runs, before the whole-machine episodes
    method = luigi.ChoiceParameter(choices=list(METHODS), default="baseline")
    feature_dim = luigi.IntParameter(default=16, description="z of the evaluated network (as TrainPerception)")
    distill_weight = luigi.FloatParameter(default=1.0, description="as TrainPerception (disco only)")

    def run(self) -> None:
        use_training_threads()  # the thread count of training, so predictions match across runs bit for bit
        super().run()

    def upstream(self) -> dict[str, StageTask]:
        return {"perception": self.clone(TrainPerception), "points": self.clone(SamplePoints),
                "annotate": self.clone(Annotate), "render": self.clone(Render)}

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.method == "baseline":  # as TrainPerception: the weight does not change a baseline
            params.pop("distill_weight", None)
        return params

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p, points, annotate, perception = self.prof, inputs["points"], inputs["annotate"], inputs["perception"]
        view_object = np.asarray(points.read("view_object"))
        ids, split = np.asarray(inputs["render"].read("object_id")), np.asarray(inputs["render"].read("split"))
        center, radius = np.asarray(points.read("center")), np.asarray(points.read("radius"))
        inst = {k: np.asarray(annotate.read(k)) for k in INSTANCE_FIELDS}
        meta = perception.stage_meta or {}
        common = {"perception_path": str(perception.path),
                  "perception_meta": {k: meta[k] for k in ("feature_dim", "levels", "forward") if k in meta},
                  "inlier_threshold": p.pose_inlier_threshold, "ransac_iterations": p.ransac_iterations,
                  "extent_quantile": p.pose_extent_quantile, "seed": self.seed, "device": device()}
        items = []
        for s in SPLITS:
            for o in np.flatnonzero(split == s).tolist():
                views = np.flatnonzero(view_object == o)
                if not len(views):
                    continue
                rows = np.flatnonzero(np.isin(inst["inst_view"], views))
                sel = views.tolist()
                items.append(Item(str(ids[o]), args={
                    "views": sel, "center": center[views], "radius": radius[views], "split": s,
                    "object_id": str(ids[o]), "instances": {k: v[rows] for k, v in inst.items()},
                    "instance_rows": rows, **common},
                    reads={"xyz": ("points", "xyz", sel), "rgb": ("points", "rgb", sel),
                           "sem": ("annotate", "sem", sel), "ins": ("annotate", "ins", sel),
                           "npcs": ("annotate", "npcs", sel)}))
        if not items:
            raise ValueError(f"Evaluate: no view of an {' or '.join(SPLITS)} object to evaluate")
        return items

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> EvaluateMeta:
        small = ("view", "view_split", "view_object", "view_confusion", "view_gt_count", "pred_tp",
                 *PREDICTION_COLUMNS)
        table: dict[str, Any] = {k: written(writer, k) for k in small}
        for k in small:  # zarr hands strings back as numpy's variable-width StringDType
            if self.contract.array(k).dtype == "str":
                table[k] = np.array(table[k].tolist(), dtype=str)
        offsets = prediction_offsets(table["view_object"], table["pred_view"], table["view"])
        pred_ins = writer.group["pred_ins"]
        assert isinstance(pred_ins, zarr.Array)
        for i, off in enumerate(offsets.tolist()):  # each item counted its predictions from 0
            own = np.asarray(pred_ins[i])
            if off and (own >= 0).any():
                pred_ins[i] = np.where(own >= 0, own + off, -1).astype(np.int32)
        table.update({k: writer.group[k] for k in PER_POINT})
        metrics = table_metrics(table, self.seed, self.prof.bootstrap_samples)
        weight = float((inputs["perception"].stage_meta or {}).get("distill_weight", 0.0))
        summary = summary_arrays(metrics, str(self.method), int(self.feature_dim), weight)
        for name, data in summary.items():
            writer.write(name, data, dims=self.contract.array(name).dims)
        title = f"{self.method} z={self.feature_dim}"
        for name, content in store_files(metrics, table, eval_arrays(inputs), title).items():
            (writer.path / name).write_bytes(content)
        for s, m in metrics.items():
            log.info("evaluate %s %s: mAP %.3f [%.3f, %.3f] AP50 %.3f mIoU %.3f (%d AP classes, %d views of %d "
                     "objects); 5°5cm %.3f, 10°10cm %.3f over %d matched", self.method, s, m.mAP, *m.mAP_ci, m.AP50,
                     m.mIoU, m.n_ap_classes, m.n_views, m.n_objects, m.acc_5_5, m.acc_10_10, m.n_matched)
        return EvaluateMeta(
            method=str(self.method), feature_dim=int(self.feature_dim), distill_weight=weight,
            perception=inputs["perception"].fingerprint, splits=list(SPLITS),
            n_views={s: m.n_views for s, m in metrics.items()}, n_predictions=len(table["pred_view"]),
            inlier_threshold=self.prof.pose_inlier_threshold, bootstrap_samples=self.prof.bootstrap_samples,
            classes_without_gt={s: [str(c + 1) for c in np.flatnonzero(np.isnan(m.ap[0]))] for s, m in
                                metrics.items()})
