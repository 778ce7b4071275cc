"""Evaluate: part segmentation and pose of one method's trained network on the `intra_test` and `outer_test` views,
from predictions only (contract `schemas.stages.EVALUATE`, evaluation in `pipeline.evaluation`).

    luigi --module tasks Evaluate --method baseline
    luigi --module tasks Evaluate --method disco --distill-weight 0
    luigi --module tasks Evaluate --method disco --feature-dim 32 --assets-root /data/gapartnet
"""

from __future__ import annotations

import io
import logging
from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np

from pipeline.evaluation.evaluate_views import EvalArrays, TruthArrays, ViewResult, evaluate_views
from pipeline.evaluation.inference import InferenceConfig
from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, N_PART_CLASSES
from pipeline.evaluation.prediction_table import prediction_table
from pipeline.evaluation.split_metrics import SplitMetrics, split_metrics
from pipeline.perception.perception_training import METHODS
from pipeline.perception.stored_weights import perception_network
from pipeline.report.eval_tables import ap_table_markdown, pose_table_markdown
from pipeline.report.segmentation_figure import segmentation_figure
from pipeline.seeding import derive_seed
from schemas import EvaluateMeta, stages
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.train_perception import TrainPerception
from tasks.training_stage import device, use_training_threads

log = logging.getLogger(__name__)
SPLITS = ("intra_test", "outer_test")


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
        perception, points, render = inputs["perception"], inputs["points"], inputs["render"]
        meta = perception.stage_meta or {}
        net, forward = perception_network(perception.group, meta, perception.path, device())
        p = self.prof
        cfg = InferenceConfig(forward=forward, inlier_threshold=p.pose_inlier_threshold,
                              ransac_iterations=p.ransac_iterations, extent_quantile=p.pose_extent_quantile)
        view_object = np.asarray(points.read("view_object"))
        object_ids, object_split = np.asarray(render.read("object_id")), np.asarray(render.read("split"))
        views = {s: np.flatnonzero(object_split[view_object] == s) for s in SPLITS}
        log.info("evaluate: %s z=%s on %s", self.method, self.feature_dim,
                 {s: f"{len(v)} views of {len(np.unique(view_object[v]))} objects" for s, v in views.items()})
        arrays = eval_arrays(inputs)
        results = {s: evaluate_views(net, arrays, v.tolist(), cfg, self.seed, device()) for s, v in views.items()}
        metrics = {s: split_metrics(results[s], object_ids[view_object[views[s]]], p.bootstrap_samples,
                                    derive_seed(self.seed, "evaluate", f"bootstrap/{s}")) for s in SPLITS}
        rows = self._write_views(writer, results, view_object, object_ids, object_split)
        self._write_rows(writer, metrics, float(meta.get("distill_weight", 0.0)))
        title = f"{self.method} z={self.feature_dim}"
        (writer.path / "ap_per_class.md").write_text(ap_table_markdown({s: metrics[s] for s in SPLITS}, title))
        (writer.path / "pose.md").write_text(pose_table_markdown(rows, title))
        for s in SPLITS:
            self._figure(writer, s, results[s], arrays)
        for s, m in metrics.items():
            log.info("evaluate %s %s: mAP %.3f [%.3f, %.3f] AP50 %.3f mIoU %.3f (%d AP classes, %d views); "
                     "5°5cm %.3f, 10°10cm %.3f over %d matched", self.method, s, m.mAP, *m.mAP_ci, m.AP50, m.mIoU,
                     m.n_ap_classes, m.n_views, m.acc_5_5, m.acc_10_10, m.n_matched)
        self._n_objects = int(sum(m.n_objects for m in metrics.values()))
        return EvaluateMeta(
            method=str(self.method), feature_dim=int(self.feature_dim), distill_weight=float(
                meta.get("distill_weight", 0.0)), perception=perception.fingerprint, splits=list(SPLITS),
            n_views={s: m.n_views for s, m in metrics.items()}, n_predictions=len(rows["pred_view"]),
            inlier_threshold=p.pose_inlier_threshold, bootstrap_samples=p.bootstrap_samples,
            classes_without_gt={s: [str(c + 1) for c in np.flatnonzero(np.isnan(m.ap[0]))] for s, m in
                                metrics.items()})

    def _write_views(self, writer: StoreWriter, results: Mapping[str, list[ViewResult]], view_object: np.ndarray,
                     object_ids: np.ndarray, object_split: np.ndarray) -> dict[str, np.ndarray]:
        """Every per-view and per-prediction array (`prediction_table`); returns them."""
        flat = [r for s in SPLITS for r in results[s]]
        arrays = prediction_table(flat, object_split[view_object], object_ids[view_object], int(self.prof.n_points))
        for spec in self.contract.arrays:
            if spec.name in arrays:
                writer.write(spec.name, arrays[spec.name], dims=spec.dims)
        return arrays

    def _write_rows(self, writer: StoreWriter, metrics: Mapping[str, SplitMetrics], distill_weight: float) -> None:
        ms = [metrics[s] for s in SPLITS]
        writer.write("ap_threshold", np.asarray(IOU_THRESHOLDS, np.float64), dims=("threshold",))
        writer.write("method", [str(self.method)] * len(ms), dims=("row",))
        writer.write("feature_dim", np.full(len(ms), int(self.feature_dim), np.int64), dims=("row",))
        writer.write("distill_weight", np.full(len(ms), distill_weight), dims=("row",))
        writer.write("split", list(SPLITS), dims=("row",))
        for name in ("mAP", "AP50", "mIoU", "acc_5_5", "acc_10_10"):
            writer.write(name, np.array([getattr(m, name) for m in ms], np.float64), dims=("row",))
        for name in ("mAP_ci", "AP50_ci", "mIoU_ci"):
            writer.write(name, np.stack([getattr(m, name) for m in ms]), dims=("row", "bound"))
        writer.write("ap", np.stack([m.ap for m in ms]), dims=("row", "threshold", "part_class"))
        writer.write("class_iou", np.stack([m.class_iou for m in ms]), dims=("row", "class"))
        for name in ("n_ap_classes", "n_iou_classes", "n_views", "n_objects", "n_matched"):
            writer.write(name, np.array([getattr(m, name) for m in ms], np.int64), dims=("row",))
        assert all(m.ap.shape == (len(IOU_THRESHOLDS), N_PART_CLASSES) for m in ms)

    def _figure(self, writer: StoreWriter, split: str, results: list[ViewResult], arrays: EvalArrays) -> None:
        if not results:
            return
        fig = segmentation_figure(results, arrays, f"{self.method} z={self.feature_dim}: {split}", n_views=4)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        import matplotlib.pyplot as plt

        plt.close(fig)
        (writer.path / f"segmentation_{split}.png").write_bytes(buf.getvalue())
