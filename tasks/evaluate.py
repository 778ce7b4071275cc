"""Evaluate: part segmentation and pose of one method's trained network on the `intra_test` and `outer_test` views,
from predictions only (contract `schemas.stages.EVALUATE`, evaluation in `pipeline.evaluation.evaluate_splits`).

    luigi --module tasks Evaluate --method baseline
    luigi --module tasks Evaluate --method disco --distill-weight 0
    luigi --module tasks Evaluate --method disco --feature-dim 32 --assets-root /data/gapartnet
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np

from pipeline.evaluation.evaluate_splits import SPLITS, evaluate_splits, store_arrays, store_files
from pipeline.evaluation.evaluate_views import EvalArrays, TruthArrays
from pipeline.evaluation.inference import InferenceConfig
from pipeline.perception.perception_training import METHODS
from pipeline.perception.stored_weights import perception_network
from schemas import EvaluateMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.train_perception import TrainPerception
from tasks.training_stage import device, use_training_threads

log = logging.getLogger(__name__)


def eval_arrays(inputs: Mapping[str, Store]) -> EvalArrays:
    """The `EvalArrays` of the points, annotate and render stores: the one place evaluation reads their array
    names. Per-view arrays stay lazy (zarr)."""
    p, a, r = inputs["points"], inputs["annotate"], inputs["render"]
    truth = TruthArrays(a["sem"], a["ins"], a["npcs"], *(a.read(n) for n in (
        "inst_view", "inst_index", "inst_class", "inst_R", "inst_t", "inst_size", "inst_joint_type",
        "inst_joint_axis", "inst_joint_origin")))
    return EvalArrays(p["xyz"], p["rgb"], p.read("center"), p.read("radius"), truth, p["pixel"],
                      p.read("render_view"), r.read("K"))


class Evaluate(StageTask):
    """Segmentation AP / mIoU and pose errors of one TrainPerception store on both test splits."""

    contract = stages.EVALUATE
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

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> EvaluateMeta:
        perception, p = inputs["perception"], self.prof
        meta = perception.stage_meta or {}
        net, forward = perception_network(perception.group, meta, perception.path, device())
        cfg = InferenceConfig(forward=forward, inlier_threshold=p.pose_inlier_threshold,
                              ransac_iterations=p.ransac_iterations, extent_quantile=p.pose_extent_quantile)
        view_object = np.asarray(inputs["points"].read("view_object"))
        ids, split = np.asarray(inputs["render"].read("object_id")), np.asarray(inputs["render"].read("split"))
        arrays, weight = eval_arrays(inputs), float(meta.get("distill_weight", 0.0))
        ev = evaluate_splits(net, arrays, view_object, ids, split, cfg, self.seed, p.bootstrap_samples, device())
        table = store_arrays(ev, view_object, ids, split, int(p.n_points), str(self.method), int(self.feature_dim),
                             weight)
        for spec in self.contract.arrays:
            writer.write(spec.name, table[spec.name], dims=spec.dims)
        for name, data in store_files(ev, table, arrays, f"{self.method} z={self.feature_dim}").items():
            (writer.path / name).write_bytes(data)
        for s, m in ev.metrics.items():
            log.info("evaluate %s %s: mAP %.3f [%.3f, %.3f] AP50 %.3f mIoU %.3f (%d AP classes, %d views of %d "
                     "objects); 5°5cm %.3f, 10°10cm %.3f over %d matched", self.method, s, m.mAP, *m.mAP_ci, m.AP50,
                     m.mIoU, m.n_ap_classes, m.n_views, m.n_objects, m.acc_5_5, m.acc_10_10, m.n_matched)
        self._n_objects = int(sum(m.n_objects for m in ev.metrics.values()))
        return EvaluateMeta(
            method=str(self.method), feature_dim=int(self.feature_dim), distill_weight=weight,
            perception=perception.fingerprint, splits=list(SPLITS), n_views={s: m.n_views for s, m in
                                                                             ev.metrics.items()},
            n_predictions=len(table["pred_view"]), inlier_threshold=p.pose_inlier_threshold,
            bootstrap_samples=p.bootstrap_samples,
            classes_without_gt={s: [str(c + 1) for c in np.flatnonzero(np.isnan(m.ap[0]))] for s, m in
                                ev.metrics.items()})
