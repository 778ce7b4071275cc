"""Instance AP and pose errors on hand-made cases whose answers are computed by hand
(`pipeline.evaluation.instance_ap`, `rotation_error`, `box_iou_3d`, joint errors)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.assets.taxonomy import symmetry_group
from pipeline.evaluation import box_iou_3d, instance_ap, rotation_error
from pipeline.evaluation.pose_errors import axis_angle_error, line_distance

N = 20


def _mask(*ranges: tuple[int, int]) -> np.ndarray:
    m = np.zeros(N, bool)
    for a, b in ranges:
        m[a:b] = True
    return m


def _ap(preds: list[tuple[np.ndarray, int, float]], gts: list[tuple[np.ndarray, int]], thresholds=(0.5,)) -> dict:
    """One view: preds (mask, class, score), gts (mask, class)."""
    pm = np.array([p[0] for p in preds]).reshape(len(preds), N)
    gm = np.array([g[0] for g in gts]).reshape(len(gts), N)
    return instance_ap([pm], [np.array([p[1] for p in preds], int)], [np.array([p[2] for p in preds])], [gm],
                       [np.array([g[1] for g in gts], int)], thresholds)


def test_a_perfect_prediction_and_a_duplicate() -> None:
    g = _mask((0, 10))
    # the duplicate after the true positive costs nothing: precision 1 at recall 1 is kept by the envelope
    assert _ap([(g, 1, 0.9), (g, 1, 0.8)], [(g, 1)])["ap"][0, 0] == pytest.approx(1.0)
    # a duplicate with the higher score but a lower IoU (0.6) takes the ground truth at 0.5, not at 0.7
    partial = _mask((0, 6))
    r = _ap([(partial, 1, 0.9), (g, 1, 0.8)], [(g, 1)], thresholds=(0.5, 0.7))
    np.testing.assert_allclose(r["ap"][:, 0], [1.0, 0.5])


def test_iou_must_be_strictly_greater_than_the_threshold() -> None:
    g, pred = _mask((0, 10)), _mask((0, 6))  # IoU exactly 0.6
    r = _ap([(pred, 1, 0.9)], [(g, 1)], thresholds=np.round(np.arange(0.5, 0.951, 0.05), 2))
    np.testing.assert_allclose(r["ap"][:, 0], [1, 1] + [0] * 8)
    assert r["mAP"] == pytest.approx(0.2) and r["AP50"] == pytest.approx(1.0) and r["classes"] == 1


def test_wrong_class_missed_instances_and_absent_classes() -> None:
    g1, g2 = _mask((0, 10)), _mask((10, 20))
    r = _ap([(g1, 2, 0.9)], [(g1, 1)])  # right points, wrong class
    assert r["ap"][0, 0] == 0.0 and np.isnan(r["ap"][0, 1]) and r["classes"] == 1 and r["mAP"] == 0.0
    assert np.isnan(r["ap"][0, 2:]).all()  # classes without ground truth are undefined, not zero
    r = _ap([(g1, 1, 0.9)], [(g1, 1), (g2, 1)])  # one of two instances found: precision 1 up to recall 0.5
    assert r["ap"][0, 0] == pytest.approx(0.5)
    r = _ap([(g1, 1, 0.9), (g2, 3, 0.4)], [(g1, 1), (g2, 3)])
    assert r["classes"] == 2 and r["mAP"] == pytest.approx(1.0)


def test_low_iou_is_a_false_positive_and_order_by_score() -> None:
    g = _mask((0, 10))
    low = _mask((0, 4))  # IoU 0.4
    # the false positive ranked first: precision 1/2 at recall 1
    assert _ap([(low, 1, 0.9), (g, 1, 0.5)], [(g, 1)])["ap"][0, 0] == pytest.approx(0.5)
    # ranked last: no cost
    assert _ap([(low, 1, 0.1), (g, 1, 0.5)], [(g, 1)])["ap"][0, 0] == pytest.approx(1.0)


def test_tied_scores_are_one_operating_point() -> None:
    g, low = _mask((0, 10)), _mask((0, 4))
    # a true and a false positive with the same score: one point, precision 1/2 at recall 1, whatever the order
    for preds in ([(g, 1, 0.5), (low, 1, 0.5)], [(low, 1, 0.5), (g, 1, 0.5)]):
        assert _ap(preds, [(g, 1)])["ap"][0, 0] == pytest.approx(0.5)


def test_ap_over_several_views_pools_the_predictions() -> None:
    g = _mask((0, 10))
    empty = np.zeros((0, N), bool)
    r = instance_ap([g[None], g[None]], [np.array([1]), np.array([1])], [np.array([0.9]), np.array([0.2])],
                    [g[None], empty], [np.array([1]), np.zeros(0, int)], (0.5,))
    # view 0: TP at 0.9; view 1 has no ground truth: its prediction is a FP at 0.2 -> AP 1
    assert r["ap"][0, 0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="part classes"):
        instance_ap([g[None]], [np.array([0])], [np.array([1.0])], [g[None]], [np.array([1])])
    with pytest.raises(ValueError, match="same views"):
        instance_ap([g[None]], [], [], [], [])


@pytest.mark.parametrize("part_class", range(1, 10))
def test_rotation_error_is_zero_over_the_symmetry_group(part_class: int) -> None:
    R_gt = Rotation.random(random_state=part_class).as_matrix()
    for G in symmetry_group(part_class):
        assert rotation_error(R_gt @ G.T, R_gt, part_class) < 1e-5


def test_rotation_error_of_known_rotations() -> None:
    R_gt = Rotation.random(random_state=3).as_matrix()

    def rz(deg: float) -> np.ndarray:
        return Rotation.from_euler("z", deg, degrees=True).as_matrix()

    assert rotation_error(R_gt @ rz(10), R_gt, 5) == pytest.approx(10.0)  # drawer: no symmetry
    assert rotation_error(R_gt @ rz(170), R_gt, 5) == pytest.approx(170.0)
    assert rotation_error(R_gt @ rz(20), R_gt, 8) == pytest.approx(10.0)  # knob: 30 degree steps about z
    assert rotation_error(R_gt @ rz(170), R_gt, 1) == pytest.approx(10.0)  # line handle: 180 about z
    rx = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    assert rotation_error(R_gt @ rx, R_gt, 4) == pytest.approx(30.0)  # door: the flip is about y, not x


def test_box_iou_of_known_boxes() -> None:
    eye, one = np.eye(3), np.ones(3)
    assert box_iou_3d((eye, np.zeros(3), one), (eye, np.zeros(3), one)) == pytest.approx(1.0)
    assert box_iou_3d((eye, np.zeros(3), one), (eye, np.array([2.0, 0, 0]), one)) == 0.0
    assert box_iou_3d((eye, np.zeros(3), one), (eye, np.array([0.5, 0, 0]), one)) == pytest.approx(1 / 3)
    # a unit cube and the same cube turned 45 degrees about z: a regular octagon of area 2(sqrt2 - 1)
    rz = Rotation.from_euler("z", 45, degrees=True).as_matrix()
    octagon = 2 * (np.sqrt(2) - 1)
    assert box_iou_3d((eye, np.zeros(3), one), (rz, np.zeros(3), one)) == pytest.approx(octagon / (2 - octagon))
    # a box inside another
    assert box_iou_3d((eye, np.zeros(3), one), (eye, np.zeros(3), 0.5 * one)) == pytest.approx(0.125)
    # touching faces only: no volume
    assert box_iou_3d((eye, np.zeros(3), one), (eye, np.array([1.0, 0, 0]), one)) == pytest.approx(0.0, abs=1e-9)


def test_joint_errors() -> None:
    assert axis_angle_error([1, 0, 0], [0, 1, 0]) == pytest.approx(90.0)
    assert axis_angle_error([1, 0, 0], [-2, 0, 0]) == pytest.approx(180.0)  # direction matters
    assert line_distance([0, 0, 0], [0, 0, 1], [3, 4, 5], [0, 0, 2]) == pytest.approx(5.0)  # parallel
    assert line_distance([0, 0, 0], [1, 0, 0], [0, 0, 2], [0, 1, 0]) == pytest.approx(2.0)  # skew


def test_the_pose_table_counts_the_matched_doors_and_drawers_within_10_degrees_10_cm() -> None:
    """Predictions: three matched doors (one within 10°10cm, one 12° off, one a failed fit: NaN), a matched drawer
    within, an unmatched door within (not counted), a matched handle within (not a door or drawer) and a matched
    door of the validation split (not a test split): 2 of 4, 1 drawer. Catches: counting unmatched predictions or
    other classes, a NaN counted as a hit, the two classes or splits not pooled."""
    from pipeline.assets.taxonomy import PART_NAMES
    from pipeline.report.eval_tables import pose_table_markdown

    door, drawer, handle = (PART_NAMES.index(n) for n in ("hinge_door", "slider_drawer", "line_fixed_handle"))
    rows = {"pred_class": [door, door, door, drawer, door, handle, door],
            "pred_split": ["intra_test", "outer_test", "intra_test", "outer_test", "intra_test", "intra_test", "val"],
            "pred_match": [0, 1, 2, 3, -1, 4, 5],
            "rot_err_deg": [3.0, 12.0, np.nan, 9.0, 1.0, 1.0, 1.0],
            "trans_err_cm": [2.0, 1.0, np.nan, 9.5, 1.0, 1.0, 1.0]}
    for k in ("scale_err", "iou_3d", "axis_err_deg", "origin_err_cm"):
        rows[k] = [0.1] * 7
    text = pose_table_markdown(rows, "test")
    assert "Doors and drawers, both test splits: 2 of 4 matched within 10°10cm (50 %); 1 of the 4 are drawers." \
        in text
    none = {**rows, "pred_match": [-1] * 7}
    assert "Doors and drawers, both test splits: none matched." in pose_table_markdown(none, "test")
