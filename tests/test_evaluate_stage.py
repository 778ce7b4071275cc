"""The Evaluate stage on the smoke profile: its store, predictions made without ground truth (labels changed after
training leave every prediction as it was), and the pose fit and AP on ground truth used as predictions."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import luigi
import numpy as np
import pytest

import stores
from pipeline.evaluation.evaluate_views import EvalArrays, ViewPrediction, evaluate_views, oracle_predictor
from pipeline.evaluation.inference import InferenceConfig
from pipeline.evaluation.split_metrics import split_metrics
from pipeline.perception.stored_weights import perception_network
from tasks import Evaluate, MakeDataset
from tasks.evaluate import eval_arrays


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


class _Permuted:
    """A per-view array whose every view comes back permuted over its points."""

    def __init__(self, arr: Any) -> None:
        self.arr = arr

    def __getitem__(self, v: int) -> np.ndarray:
        return np.random.default_rng(v).permutation(np.asarray(self.arr[v]))


def _shuffled(arrays: EvalArrays) -> EvalArrays:
    """The arrays with every label of every view replaced (sem, ins, npcs permuted over points; boxes moved): a
    prediction that reads none of them cannot change."""
    t = arrays.truth
    truth = replace(t, sem=_Permuted(t.sem), ins=_Permuted(t.ins), npcs=_Permuted(t.npcs), inst_t=t.inst_t + 1.0)
    return replace(arrays, truth=truth)


def test_predictions_do_not_depend_on_the_labels(evaluated: Path) -> None:
    names = ("points", "annotate", "render")
    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in names}
    perception = stores.open("perception", root=evaluated)
    net, forward = perception_network(perception.group, perception.stage_meta, perception.path)
    views = [int(v) for v in np.asarray(stores.open("evaluate", root=evaluated).read("view"))[:4]]
    # every point foreground and every proposal kept: the smoke network's predictions are then never empty
    cfg = InferenceConfig(forward=replace(forward, fg_threshold=0.0), score_threshold=0.0, ransac_iterations=20)
    arrays = eval_arrays(inputs)
    real = evaluate_views(net, arrays, views, cfg, seed=0, progress=False)
    fake = evaluate_views(net, _shuffled(arrays), views, cfg, seed=0, progress=False)
    assert all(len(r.prediction.classes) > 0 and np.any(r.prediction.sem > 0) for r in real), \
        "non-empty predictions (else the comparison shows nothing)"
    for a, b in zip(real, fake, strict=True):
        assert np.array_equal(a.prediction.sem, b.prediction.sem)
        assert np.array_equal(a.prediction.masks, b.prediction.masks)
        assert np.array_equal(a.prediction.npcs, b.prediction.npcs)
        assert all(np.array_equal(p.R, q.R, equal_nan=True) for p, q in zip(a.poses, b.poses, strict=True))
    assert any(not np.array_equal(a.confusion, b.confusion) for a, b in zip(real, fake, strict=True)), \
        "the shuffled labels must change the scores (else this test shows nothing)"


def test_ground_truth_as_prediction_scores_perfectly_through_the_same_path(evaluated: Path) -> None:
    """The annotate store's ground truth dressed as predictions (`oracle_predictor`) through `evaluate_views` and
    `split_metrics`, the path the network's predictions take: mAP 1, AP50 1, mIoU 1, every instance matched with
    rotation error 0 and joint axis error 0, and translation / scale error 0 wherever the visible points reach a
    face on every axis (the box is the symmetric NPCS extent)."""
    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in ("points", "annotate", "render")}
    annotate = inputs["annotate"]
    views = [int(v) for v in np.asarray(stores.open("evaluate", root=evaluated).read("view"))]
    cfg = InferenceConfig(inlier_threshold=1e-3, ransac_iterations=20)
    arrays = eval_arrays(inputs)
    results = evaluate_views(oracle_predictor(arrays.truth), arrays, views, cfg, seed=0, progress=False)
    objects = np.asarray(stores.open("evaluate", root=evaluated).read("view_object"))
    m = split_metrics(results, objects, samples=20, seed=0)
    assert m.mAP == pytest.approx(1.0) and m.AP50 == pytest.approx(1.0) and m.mIoU == pytest.approx(1.0)
    assert m.n_matched == sum(len(r.gt.classes) for r in results) > 10
    size_gt = np.asarray(annotate.read("inst_size"))
    exact = 0
    for r in results:
        gt = r.gt
        npcs = np.asarray(annotate["npcs"][r.view])
        for k, pose in enumerate(r.poses):
            if int(r.prediction.masks[k].sum()) < cfg.pose_min_points:
                continue
            assert pose.ok and r.match[k] == k
            assert r.errors["rot_err_deg"][k] < 0.05
            if np.isfinite(r.errors["axis_err_deg"][k]):
                assert r.errors["axis_err_deg"][k] < 0.05
            row = gt.rows[k]
            reach = np.abs(npcs[r.prediction.masks[k]]).max(0) * 2 * np.linalg.norm(size_gt[row])
            if np.allclose(reach, size_gt[row], rtol=1e-3):
                assert r.errors["trans_err_cm"][k] < 0.05 and r.errors["scale_err"][k] < 1e-3
                assert r.errors["iou_3d"][k] > 0.99
                exact += 1
    assert exact >= 5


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


def test_the_pose_fit_follows_the_predicted_npcs(evaluated: Path) -> None:
    """The ground truth as predictions, but each instance's NPCS turned by a known Q (npcs · Q, i.e. Qᵀ per point):
    since p = s R npcs + t, the fitted rotation is R Q. Catches: the fit reading the annotated NPCS."""
    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in ("points", "annotate", "render")}
    arrays = eval_arrays(inputs)
    views = [int(v) for v in np.asarray(stores.open("evaluate", root=evaluated).read("view"))][:6]
    a = np.deg2rad(30.0)
    Q = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    oracle = oracle_predictor(arrays.truth)

    def turned(xyz: np.ndarray, rgb: np.ndarray, v: int) -> ViewPrediction:
        p = oracle(xyz, rgb, v)
        return replace(p, npcs=(p.npcs.astype(np.float64) @ Q).astype(np.float32))

    cfg = InferenceConfig(inlier_threshold=1e-3, ransac_iterations=20)
    checked = 0
    for r in evaluate_views(turned, arrays, views, cfg, seed=0, progress=False):
        for k, pose in enumerate(r.poses):
            if pose.ok and r.match[k] >= 0:
                np.testing.assert_allclose(pose.R, r.gt.R[r.match[k]] @ Q, atol=2e-3)
                checked += 1
    assert checked >= 3
