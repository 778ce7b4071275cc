"""Evaluate's per-item function: one test object's views through the trained network -> their rows of the evaluate
store (`evaluate_splits.object_table`). Runs in the stage's process or a worker; the network is read once per
process and store (`stored_weights.cached_network`). The ground truth arrives with the views (for scoring only,
after the predictions are made: `evaluate_views`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from models.perception_net import PerceptionNet
from pipeline.evaluation.evaluate_splits import object_table
from pipeline.evaluation.evaluate_views import EvalArrays, Predictor, TruthArrays, ViewResult, evaluate_views
from pipeline.evaluation.inference import InferenceConfig
from pipeline.perception.stored_weights import cached_network

INSTANCE_FIELDS = ("inst_view", "inst_index", "inst_class", "inst_R", "inst_t", "inst_size", "inst_joint_type",
                   "inst_joint_axis", "inst_joint_origin")
"""the annotate store's instance-table arrays an object's item carries (its views' rows of them)"""


def object_arrays(xyz: np.ndarray, rgb: np.ndarray, sem: np.ndarray, ins: np.ndarray, npcs: np.ndarray,
                  views: Sequence[int], center: np.ndarray, radius: np.ndarray, instances: Mapping[str, np.ndarray]
                  ) -> EvalArrays:
    """`EvalArrays` of one object's views alone (row i: view `views[i]` of the points store): points xyz (V,N,3)
    camera frame and rgb (V,N,3) uint8, unit-ball centre (V,3) and radius (V,), labels sem / ins (V,N) and npcs
    (V,N,3), and `instances` the `INSTANCE_FIELDS` of their annotated instances (inst_view in points-store rows)."""
    local = {int(v): i for i, v in enumerate(views)}
    inst_view = np.asarray(instances["inst_view"])
    if not set(inst_view.tolist()) <= set(local):
        raise ValueError(f"instances of views outside {list(local)}")
    truth = TruthArrays(sem, ins, npcs, np.array([local[int(v)] for v in inst_view], np.int64),
                        *(np.asarray(instances[k]) for k in INSTANCE_FIELDS[1:]))
    return EvalArrays(xyz, rgb, np.asarray(center), np.asarray(radius), truth)


def object_results(predict: PerceptionNet | Predictor, arrays: EvalArrays, views: Sequence[int],
                   instance_rows: np.ndarray, cfg: InferenceConfig, seed: int, device: str = "cpu"
                   ) -> list[ViewResult]:
    """`evaluate_views` of an object's `object_arrays`, as if its views had been evaluated among all: seeds and
    `ViewResult.view` from their points-store rows `views`, the matched instances as rows of the whole instance
    table (`instance_rows` (I,): the row of each of the object's instances)."""
    results = evaluate_views(predict, arrays, range(len(views)), cfg, seed, device, progress=False,
                             ids=[int(v) for v in views])
    rows = np.asarray(instance_rows, np.int64)
    for r in results:
        r.gt.rows = rows[r.gt.rows]
    return results


def evaluate_object(xyz: np.ndarray, rgb: np.ndarray, sem: np.ndarray, ins: np.ndarray, npcs: np.ndarray,
                    views: list[int], center: np.ndarray, radius: np.ndarray, instances: Mapping[str, np.ndarray],
                    instance_rows: np.ndarray, split: str, object_id: str, perception_path: str,
                    perception_meta: Mapping[str, Any], inlier_threshold: float, ransac_iterations: int,
                    extent_quantile: float, seed: int, device: str = "cpu", face_classes: Sequence[int] = (),
                    test_time_views: int = 1, hinge_classes: Sequence[int] = ()) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Evaluate one object's views (arguments as `object_arrays` and `object_results`) with the network of the
    perception store at `perception_path` (its stage meta `perception_meta`) and the pose fit's settings. Returns
    the object's table (`object_table`, pred_ins counting from its first prediction) and no info."""
    arrays = object_arrays(xyz, rgb, sem, ins, npcs, views, center, radius, instances)
    net, forward = cached_network(perception_path, perception_meta, device)
    cfg = InferenceConfig(forward=forward, inlier_threshold=inlier_threshold, ransac_iterations=ransac_iterations,
                          extent_quantile=extent_quantile, face_classes=tuple(face_classes),
                          test_time_views=test_time_views, hinge_classes=tuple(hinge_classes))
    results = object_results(net, arrays, views, instance_rows, cfg, seed, device)
    return object_table(results, split, object_id, int(np.asarray(xyz).shape[1])), {}
