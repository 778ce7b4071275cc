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
from shared_fixtures import copy_root

import stores
from pipeline.evaluation.evaluate_views import EvalArrays, ViewPrediction, evaluate_views, oracle_predictor
from pipeline.evaluation.inference import InferenceConfig
from pipeline.evaluation.split_metrics import split_metrics
from pipeline.perception.stored_weights import perception_network
from schemas import stages
from tasks import Evaluate
from tasks.evaluate import eval_arrays


def build(task: luigi.Task) -> bool:
    return bool(luigi.build([task], local_scheduler=True, log_level="WARNING"))


@pytest.fixture(scope="module")
def evaluated(smoke_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = copy_root(smoke_data, tmp_path_factory.mktemp("eval") / "stores")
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


def test_a_doors_hinge_follows_its_handle_through_evaluate_views(evaluated: Path) -> None:
    """The ground truth as predictions, but every door's NPCS turned by a quarter turn about its normal (the hinge
    on the wrong edge): with the door among `hinge_classes` its fitted rotation is the annotated one again wherever
    a handle on it was fitted, without it the quarter turn stays. Catches: `evaluate_views` not calling
    `resolve_hinges`, or the config's classes not read."""
    from pipeline.evaluation.pose_errors import rotation_angle

    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in ("points", "annotate", "render")}
    arrays = eval_arrays(inputs)
    views = [int(v) for v in np.asarray(stores.open("evaluate", root=evaluated).read("view"))]
    Q = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    oracle = oracle_predictor(arrays.truth)

    def turned(xyz: np.ndarray, rgb: np.ndarray, v: int) -> ViewPrediction:
        p = oracle(xyz, rgb, v)
        door = p.masks[p.classes == 4].any(0) if len(p.classes) else np.zeros(len(xyz), bool)
        npcs = p.npcs.astype(np.float64)
        npcs[door] = npcs[door] @ Q
        return replace(p, npcs=npcs.astype(np.float32))

    errors: dict[bool, list[float]] = {}
    for on in (False, True):
        cfg = InferenceConfig(inlier_threshold=1e-3, ransac_iterations=20, hinge_classes=(4,) if on else ())
        errors[on] = [rotation_angle(r.poses[k].R, r.gt.R[r.match[k]])
                      for r in evaluate_views(turned, arrays, views, cfg, seed=0, progress=False)
                      for k in range(len(r.poses))
                      if r.prediction.classes[k] == 4 and r.poses[k].ok and r.match[k] >= 0]
    assert errors[False] and min(errors[False]) > 80.0  # every matched door a quarter turn off
    fixed = [e for e in errors[True] if e < 1.0]
    assert len(fixed) >= 2, f"doors put back by their handle: {len(fixed)} of {len(errors[True])}"


def test_objects_evaluated_one_by_one_give_the_table_and_metrics_of_one_pass(evaluated: Path) -> None:
    """Evaluate's items: each test object's views alone (`object_arrays`, `object_results`, `object_table`), their
    tables concatenated as the runner does and pred_ins moved by `prediction_offsets`, then `table_metrics` on
    the table alone: the same predictions, poses, matches, instance rows and metrics as one `evaluate_views` pass
    over every view with `split_metrics`. A permissive forward (every point foreground, every proposal kept) gives
    the smoke network predictions to compare. Catches: an item's pred_ins left uncounted, matches left as an
    object's own instance rows, pose seeds from an item's row instead of the view's, metrics that differ when read
    from the table."""
    from pipeline.evaluation.evaluate_object import INSTANCE_FIELDS, object_arrays, object_results
    from pipeline.evaluation.evaluate_splits import SPLITS, object_table, prediction_offsets, table_metrics
    from pipeline.evaluation.prediction_table import prediction_table
    from pipeline.seeding import derive_seed

    inputs: Mapping[str, Any] = {n: stores.open(n, root=evaluated) for n in ("points", "annotate", "render")}
    points, annotate = inputs["points"], inputs["annotate"]
    perception = stores.open("perception", root=evaluated)
    net, forward = perception_network(perception.group, perception.stage_meta, perception.path)
    cfg = InferenceConfig(forward=replace(forward, fg_threshold=0.0), score_threshold=0.0, ransac_iterations=10)
    ev = stores.open("evaluate", root=evaluated)
    views, view_object = np.asarray(ev.read("view")), np.array(ev.read("view_object").tolist())
    view_split = np.array(ev.read("view_split").tolist())
    inst = {k: np.asarray(annotate.read(k)) for k in INSTANCE_FIELDS}
    center, radius = np.asarray(points.read("center")), np.asarray(points.read("radius"))
    tables = []
    for obj in dict.fromkeys(view_object.tolist()):  # objects in table order, as Evaluate's items
        vs = views[view_object == obj]
        rows = np.flatnonzero(np.isin(inst["inst_view"], vs))
        sel = vs.tolist()
        arrays = object_arrays(*(np.asarray(s[n].get_orthogonal_selection((np.asarray(sel),))) for s, n in (
            (points, "xyz"), (points, "rgb"), (annotate, "sem"), (annotate, "ins"), (annotate, "npcs"))),
            sel, center[vs], radius[vs], {k: v[rows] for k, v in inst.items()})
        tables.append(object_table(object_results(net, arrays, sel, rows, cfg, seed=0), str(view_split[
            view_object == obj][0]), str(obj), points["xyz"].shape[1]))
    table = {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
    offsets = prediction_offsets(table["view_object"], table["pred_view"], table["view"])
    table["pred_ins"] = np.where(table["pred_ins"] >= 0, table["pred_ins"] + offsets[:, None], -1)

    whole = evaluate_views(net, eval_arrays(inputs), views.tolist(), cfg, seed=0, progress=False)
    split_of = {int(v): str(s) for v, s in zip(views, view_split, strict=True)}
    object_of = {int(v): str(o) for v, o in zip(views, view_object, strict=True)}
    expected = prediction_table(whole, split_of, object_of, points["xyz"].shape[1])
    # matched predictions exist, so the pose errors compared below are not all NaN (the smoke data's count depends on
    # the machine: 3 on an AMD EPYC with AVX-512, more on the earlier machine)
    assert len(expected["pred_view"]) > 20 and (expected["pred_match"] >= 0).sum() > 0, "predictions to compare"
    assert len(tables) > 1 and np.count_nonzero(offsets) > 0, "items after the first hold predictions"
    for name in ("view", "pred_view", "pred_ins", "pred_class", "pred_score", "pred_match", "pred_sem"):
        assert np.array_equal(table[name], expected[name]), name
    for name in ("pred_R", "rot_err_deg", "trans_err_cm", "pred_match_iou"):
        np.testing.assert_array_equal(table[name], expected[name], err_msg=name)
    got = table_metrics(table, seed=0, bootstrap_samples=20)
    for s in SPLITS:
        in_split = [r for r in whole if split_of[r.view] == s]
        want = split_metrics(in_split, np.array([object_of[r.view] for r in in_split]), 20,
                             derive_seed(0, "evaluate", f"bootstrap/{s}"))
        for name in ("mAP", "AP50", "mIoU", "acc_5_5", "acc_10_10", "n_matched", "n_objects"):
            assert getattr(got[s], name) == pytest.approx(getattr(want, name), nan_ok=True), (s, name)
        np.testing.assert_allclose(got[s].mAP_ci, want.mAP_ci)
        np.testing.assert_allclose(got[s].ap, want.ap)


def test_a_killed_evaluate_resumes_with_the_objects_it_had_finished(evaluated: Path, tmp_path: Path) -> None:
    """Evaluate on the per-item runner: SIGKILLed once some objects are done, the re-run evaluates only the others
    and writes the store an uninterrupted run wrote (every array the same)."""
    import os
    import shutil

    from store_helpers import kill_luigi_when

    root = tmp_path / "root"
    shutil.copytree(evaluated, root, ignore=lambda d, names: ["evaluate"] if Path(d) == evaluated else [])
    work = root / "evaluate"
    env = dict(os.environ, DISCO_STORE_ROOT=str(root), DISCO_NO_LOG_FILE="1")
    kill_luigi_when(["Evaluate", "--profile", "smoke", "--method", "baseline"], env,
                    lambda: len(list(work.glob("*.work/*.done.json"))) >= 3, 300, "Evaluate made no progress")
    kept = len(list(work.glob("*.work/*.done.json")))
    assert not list(work.glob("*.zarr")), "no store under its final name after the kill"
    clean = stores.open("evaluate", root=evaluated)
    n_objects = len(set(np.asarray(clean.read("view_object")).tolist()))
    assert 3 <= kept < n_objects
    resumed = Evaluate(profile="smoke", store_root=str(root), method="baseline")
    assert build(resumed)
    assert (resumed.reused, resumed.computed) == (kept, n_objects - kept), "the resume reuses the finished objects"
    again = stores.open("evaluate", root=root)
    assert again.fingerprint == clean.fingerprint
    names = [name for name, _ in clean.arrays()]
    assert set(stages.EVALUATE.names) <= set(names)
    for name in names:
        a, b = np.asarray(again.read(name)), np.asarray(clean.read(name))
        assert a.shape == b.shape and (np.array_equal(a, b, equal_nan=True) if a.dtype.kind == "f" else
                                       np.array_equal(a, b)), name
