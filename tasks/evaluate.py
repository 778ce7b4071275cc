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

from pipeline.evaluation.evaluate_views import POSE_ERRORS, ViewResult, evaluate_views
from pipeline.evaluation.inference import InferenceConfig
from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, N_PART_CLASSES
from pipeline.evaluation.split_metrics import SplitMetrics, split_metrics
from pipeline.geometry.boxes import box_corners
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


class Evaluate(StageTask):
    """Segmentation AP / mIoU and pose errors of one TrainPerception store on both test splits."""

    contract = stages.EVALUATE
    PROFILE_FIELDS = ("pose_inlier_threshold", "ransac_iterations", "bootstrap_samples")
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
                              ransac_iterations=p.ransac_iterations)
        view_object = np.asarray(points.read("view_object"))
        object_ids, object_split = np.asarray(render.read("object_id")), np.asarray(render.read("split"))
        views = {s: np.flatnonzero(object_split[view_object] == s) for s in SPLITS}
        log.info("evaluate: %s z=%s on %s", self.method, self.feature_dim,
                 {s: f"{len(v)} views of {len(np.unique(view_object[v]))} objects" for s, v in views.items()})
        results = {s: evaluate_views(net, inputs, v.tolist(), cfg, self.seed, device()) for s, v in views.items()}
        metrics = {s: split_metrics(results[s], object_ids[view_object[views[s]]], p.bootstrap_samples,
                                    derive_seed(self.seed, "evaluate", f"bootstrap/{s}")) for s in SPLITS}
        rows = self._write_views(writer, results, view_object, object_ids, object_split)
        self._write_rows(writer, metrics, float(meta.get("distill_weight", 0.0)))
        title = f"{self.method} z={self.feature_dim}"
        (writer.path / "ap_per_class.md").write_text(ap_table_markdown({s: metrics[s] for s in SPLITS}, title))
        (writer.path / "pose.md").write_text(pose_table_markdown(rows, title))
        for s in SPLITS:
            self._figure(writer, s, results[s], inputs)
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
                     object_ids: np.ndarray, object_split: np.ndarray) -> dict[str, list[Any]]:
        """Every per-view and per-prediction array; returns the prediction table's columns."""
        flat = [r for s in SPLITS for r in results[s]]
        n_points = int(self.prof.n_points)
        pred_ins = np.full((len(flat), n_points), -1, np.int32)
        rows: dict[str, list[Any]] = {k: [] for k in (
            "pred_view", "pred_split", "pred_class", "pred_score", "pred_n_points", "pred_pose_ok", "pred_R",
            "pred_t", "pred_size", "pred_bbox", "pred_joint_type", "pred_joint_axis", "pred_joint_origin",
            "pred_match", "pred_match_iou", *POSE_ERRORS)}
        for i, r in enumerate(flat):
            pr = r.prediction
            gt_rows = r.gt.rows
            own = pr.point_instance()
            pred_ins[i] = np.where(own >= 0, own + len(rows["pred_view"]), -1)
            for k, pose in enumerate(r.poses):
                rows["pred_view"].append(r.view)
                rows["pred_split"].append(str(object_split[view_object[r.view]]))
                rows["pred_class"].append(int(pr.classes[k]))
                rows["pred_score"].append(float(pr.scores[k]))
                rows["pred_n_points"].append(int(pr.masks[k].sum()))
                rows["pred_pose_ok"].append(bool(pose.ok))
                rows["pred_R"].append(pose.R)
                rows["pred_t"].append(pose.t)
                rows["pred_size"].append(pose.size)
                rows["pred_bbox"].append(box_corners(pose.R, pose.t, pose.size) if pose.ok else np.full((8, 3), np.nan))
                rows["pred_joint_type"].append(pose.joint_type)
                rows["pred_joint_axis"].append(pose.joint_axis if pose.joint_axis is not None else np.zeros(3))
                rows["pred_joint_origin"].append(pose.joint_origin if pose.joint_origin is not None else np.zeros(3))
                m = int(r.match[k])
                rows["pred_match"].append(int(gt_rows[m]) if m >= 0 else -1)
                rows["pred_match_iou"].append(float(r.match_iou[k]))
                for e in POSE_ERRORS:
                    rows[e].append(float(r.errors[e][k]))
        for spec in self.contract.arrays:
            if spec.dims[0] != "prediction":
                continue
            values = rows[spec.name]
            shape = {"pred_R": (0, 3, 3), "pred_bbox": (0, 8, 3)}.get(spec.name, (0, 3) if spec.dims[1:] else (0,))
            data = np.asarray(values, dtype=None if spec.dtype == "str" else spec.dtype) if values else np.zeros(
                shape, dtype=str if spec.dtype == "str" else spec.dtype)
            writer.write(spec.name, data, dims=spec.dims)
        writer.write("view", np.array([r.view for r in flat], np.int64), dims=("view",))
        writer.write("view_split", [str(object_split[view_object[r.view]]) for r in flat], dims=("view",))
        writer.write("view_object", [str(object_ids[view_object[r.view]]) for r in flat], dims=("view",))
        writer.write("pred_sem", np.stack([r.prediction.sem for r in flat]).astype(np.int8) if flat else
                     np.zeros((0, n_points), np.int8), dims=("view", "point"))
        writer.write("pred_fg", np.stack([r.prediction.fg_score for r in flat]) if flat else
                     np.zeros((0, n_points), np.float32), dims=("view", "point"))
        writer.write("pred_ins", pred_ins, dims=("view", "point"))
        writer.write("pred_npcs", np.stack([r.prediction.npcs for r in flat]) if flat else
                     np.zeros((0, n_points, 3), np.float32), dims=("view", "point", "xyz"))
        return rows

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

    def _figure(self, writer: StoreWriter, split: str, results: list[ViewResult], inputs: Mapping[str, Store]) -> None:
        if not results:
            return
        fig = segmentation_figure(results, inputs, f"{self.method} z={self.feature_dim}: {split}", n_views=4)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        import matplotlib.pyplot as plt

        plt.close(fig)
        (writer.path / f"segmentation_{split}.png").write_bytes(buf.getvalue())
