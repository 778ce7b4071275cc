"""The Evaluate stage on the smoke profile: its store, predictions made without ground truth (labels changed after
training leave every prediction as it was), and the pose fit and AP on ground truth used as predictions."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import luigi
import numpy as np
import pytest

import stores
from models.perception_net import PerceptionNet
from pipeline.assets.recipes import joint_from_box
from pipeline.evaluation import instance_ap, rotation_error
from pipeline.evaluation.evaluate_views import evaluate_views
from pipeline.evaluation.inference import InferenceConfig, fit_pose
from pipeline.evaluation.pose_errors import axis_angle_error
from pipeline.perception.inputs import network_input
from tasks import Evaluate, MakeDataset
from tasks.training_stage import read_weights


def build(task: luigi.Task) -> bool:
    return bool(luigi.build([task], local_scheduler=True, log_level="WARNING"))


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("eval")
    assert build(MakeDataset(profile="smoke", store_root=str(root)))
    assert build(Evaluate(profile="smoke", store_root=str(root), method="baseline"))
    return root


def test_evaluate_store_holds_both_splits(evaluated: Path) -> None:
    ev = stores.open("evaluate", root=evaluated)
    points = stores.open("points", root=evaluated)
    render = stores.open("render", root=evaluated)
    split_of_view = np.asarray(render.read("split"))[np.asarray(points.read("view_object"))]
    assert [str(s) for s in ev.read("split")] == ["intra_test", "outer_test"]
    for i, s in enumerate(("intra_test", "outer_test")):
        assert int(ev.read("n_views")[i]) == int((split_of_view == s).sum()) > 0
    assert set(np.asarray(ev.read("view_split")).tolist()) == {"intra_test", "outer_test"}
    assert not np.isin(np.asarray(ev.read("view")), np.flatnonzero(split_of_view == "train")).any()
    for name in ("mAP", "AP50", "mIoU"):
        v = np.asarray(ev.read(name))
        assert v.shape == (2,) and np.all((np.isnan(v)) | ((v >= 0) & (v <= 1)))
    ci = np.asarray(ev.read("mAP_ci"))
    assert ci.shape == (2, 2)
    assert np.asarray(ev.read("ap")).shape == (2, 10, 9)
    meta = ev.stage_meta
    assert meta["method"] == "baseline" and set(meta["classes_without_gt"]) == {"intra_test", "outer_test"}
    n_pred = len(ev.read("pred_class"))
    assert meta["n_predictions"] == n_pred
    pred_ins = np.asarray(ev.read("pred_ins"))
    assert pred_ins.max() < n_pred
    for f in ("ap_per_class.md", "pose.md", "segmentation_intra_test.png", "segmentation_outer_test.png"):
        assert (ev.path / f).stat().st_size > 100, f
    assert "| part class |" in (ev.path / "ap_per_class.md").read_text()


class _Shuffled:
    """The annotate store with every label of every view replaced (sem, ins, npcs permuted over points; boxes
    moved): a prediction that reads none of them cannot change."""

    def __init__(self, store: Any) -> None:
        self.store = store

    def read(self, name: str) -> np.ndarray:
        arr = np.asarray(self.store.read(name))
        if name in ("inst_t",):
            return arr + 1.0
        return arr

    def __getitem__(self, name: str) -> Any:
        arr = self.store[name]

        class _Rows:
            def __getitem__(self, v: int) -> np.ndarray:
                x = np.asarray(arr[v])
                return np.random.default_rng(v).permutation(x)

        return _Rows() if name in ("sem", "ins", "npcs") else arr


def test_predictions_do_not_depend_on_the_labels(evaluated: Path) -> None:
    names = ("points", "annotate", "render")
    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in names}
    perception = stores.open("perception", root=evaluated)
    net = PerceptionNet(int(perception.stage_meta["feature_dim"]))
    net.load_state_dict(read_weights(perception, "net"))
    views = [int(v) for v in np.asarray(stores.open("evaluate", root=evaluated).read("view"))[:4]]
    cfg = InferenceConfig(voxel_size=0.03, ransac_iterations=20)
    real = evaluate_views(net, inputs, views, cfg, seed=0, progress=False)
    fake = evaluate_views(net, {**inputs, "annotate": _Shuffled(inputs["annotate"])}, views, cfg, seed=0,
                          progress=False)
    for a, b in zip(real, fake, strict=True):
        assert np.array_equal(a.prediction.sem, b.prediction.sem)
        assert np.array_equal(a.prediction.masks, b.prediction.masks)
        assert np.array_equal(a.prediction.npcs, b.prediction.npcs)
        assert all(np.array_equal(p.R, q.R, equal_nan=True) for p, q in zip(a.poses, b.poses, strict=True))
    assert any(not np.array_equal(a.confusion, b.confusion) for a, b in zip(real, fake, strict=True)), \
        "the shuffled labels must change the scores (else this test shows nothing)"


def test_ground_truth_as_prediction_scores_perfectly_and_fits_exact_rotations(evaluated: Path) -> None:
    points, annotate = stores.open("points", root=evaluated), stores.open("annotate", root=evaluated)
    iv, ii, ic = (np.asarray(annotate.read(n)) for n in ("inst_view", "inst_index", "inst_class"))
    R_gt, S_gt = np.asarray(annotate.read("inst_R")), np.asarray(annotate.read("inst_size"))
    axis_gt, jtype = np.asarray(annotate.read("inst_joint_axis")), np.asarray(annotate.read("inst_joint_type"))
    center, radius = np.asarray(points.read("center")), np.asarray(points.read("radius"))
    views = sorted(set(iv.tolist()))[:6]
    masks, classes = [], []
    cfg = InferenceConfig(inlier_threshold=1e-3, ransac_iterations=20)
    checked = 0
    for v in views:
        ins = np.asarray(annotate["ins"][v])
        rows = np.flatnonzero(iv == v)
        masks.append(np.stack([ins == ii[r] for r in rows]))
        classes.append(ic[rows].astype(int))
        xyz, _ = network_input(np.asarray(points["xyz"][v]), np.asarray(points["rgb"][v]), center[v],
                               float(radius[v]))
        npcs = np.asarray(annotate["npcs"][v])
        for r in rows:
            m = ins == ii[r]
            if m.sum() < 20:
                continue
            pose = fit_pose(npcs[m].astype(np.float64), xyz[m].astype(np.float64), int(ic[r]), center[v],
                            float(radius[v]), cfg, seed=1)
            assert pose.ok and pose.inliers.mean() > 0.99
            assert rotation_error(pose.R, R_gt[r], int(ic[r])) < 0.05
            assert pose.scale == pytest.approx(float(np.linalg.norm(S_gt[r])), rel=1e-3)
            jt, axis, _ = joint_from_box(int(ic[r]), pose.R, pose.t, pose.size)
            if str(jtype[r]) != "fixed":
                assert axis is not None and axis_angle_error(axis, axis_gt[r]) < 0.1
            checked += 1
    assert checked >= 3
    perfect = instance_ap(masks, classes, [np.ones(len(c)) for c in classes], masks, classes)
    assert perfect["mAP"] == pytest.approx(1.0) and perfect["AP50"] == pytest.approx(1.0)


def test_evaluate_follows_the_network_it_names(evaluated: Path) -> None:
    """Evaluate's DAG trains what it evaluates: another feature dimension or method is another TrainPerception
    upstream and another store; a baseline ignores the distillation weight, as TrainPerception does."""
    base = Evaluate(profile="smoke", store_root=str(evaluated), method="baseline")
    wide = Evaluate(profile="smoke", store_root=str(evaluated), method="baseline", feature_dim=8)
    assert wide.requires()["perception"].feature_dim == 8 and wide.fingerprint != base.fingerprint
    assert Evaluate(profile="smoke", store_root=str(evaluated), method="baseline",
                    distill_weight=0.0).fingerprint == base.fingerprint
    disco = Evaluate(profile="smoke", store_root=str(evaluated), method="disco", distill_weight=0.0)
    assert disco.requires()["perception"].method == "disco" and disco.fingerprint != base.fingerprint
