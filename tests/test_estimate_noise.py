"""The noisy oracle of the tolerance curve (`pipeline.manipulation.estimate_noise`): each part box moved by exactly
the error asked for, the same directions at every magnitude, the joint and handle derived from the moved boxes,
and `--estimate-noise` checked before any work."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.estimate_noise import EstimateNoise, noise_rng, noisy_estimate, parse_noise, perturb_box
from pipeline.manipulation.start_state import oracle_estimate
from pipeline.manipulation.targets import Box

DOOR, HANDLE = PART_BY_NAME["hinge_door"].id, PART_BY_NAME["line_fixed_handle"].id


def _boxes() -> dict[str, tuple[int, Box]]:
    """A 40 × 60 cm door (2 cm thick, facing +z) with a bar handle 3 cm in front of it, object frame."""
    door = Box(np.eye(3), np.array([0.0, 0.0, 0.0]), np.array([0.4, 0.6, 0.02]))
    handle = Box(np.eye(3), np.array([0.15, 0.0, 0.04]), np.array([0.02, 0.12, 0.02]))
    return {"link_door": (DOOR, door), "link_handle": (HANDLE, handle)}


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(Ra.T @ Rb).magnitude()))


def test_each_box_moves_by_exactly_the_error_asked_for() -> None:
    box = _boxes()["link_door"][1]
    for shift, turn in ((0.02, 0.0), (0.0, 10.0), (0.04, 5.0)):
        moved = perturb_box(box, EstimateNoise(shift, turn), np.random.default_rng(3))
        assert np.linalg.norm(moved.t - box.t) == pytest.approx(shift)
        assert _angle(box.R, moved.R) == pytest.approx(turn)
        assert np.array_equal(moved.size, box.size) and np.allclose(moved.R.T @ moved.R, np.eye(3))
    small = perturb_box(box, EstimateNoise(0.01, 5.0), np.random.default_rng(3))
    large = perturb_box(box, EstimateNoise(0.04, 20.0), np.random.default_rng(3))
    np.testing.assert_allclose(large.t - box.t, 4 * (small.t - box.t), atol=1e-12)  # the same direction
    assert _angle(small.R, large.R) == pytest.approx(15.0)  # about the same axis
    exact = perturb_box(box, EstimateNoise(), np.random.default_rng(3))
    assert np.array_equal(exact.t, box.t) and np.allclose(exact.R, box.R)


def test_the_joint_and_handle_come_from_the_moved_boxes() -> None:
    boxes, T = _boxes(), np.eye(4)
    T[:3, 3] = [0.6, 0.0, 0.4]
    exact = oracle_estimate(boxes, "link_door", "open_door", T, 1.0)
    zero = noisy_estimate(boxes, "link_door", "open_door", T, 1.0, EstimateNoise(), noise_rng(5))
    np.testing.assert_allclose(zero.joint_axis, exact.joint_axis, atol=1e-12)
    np.testing.assert_allclose(zero.joint_origin, exact.joint_origin, atol=1e-12)
    noisy = noisy_estimate(boxes, "link_door", "open_door", T, 1.0, EstimateNoise(0.02, 10.0), noise_rng(5))
    assert np.linalg.norm(noisy.box.t - exact.box.t) == pytest.approx(0.02)
    assert _angle(exact.box.R, noisy.box.R) == pytest.approx(10.0)
    tilt = np.degrees(np.arccos(np.clip(abs(noisy.joint_axis @ exact.joint_axis), -1, 1)))
    assert 0.1 < tilt <= 10.0 + 1e-9  # the hinge follows the moved door box
    assert noisy.handle is not None and exact.handle is not None
    assert np.linalg.norm(noisy.handle.t - exact.handle.t) == pytest.approx(0.02)  # the handle moved on its own
    assert not np.allclose(noisy.handle.t - exact.handle.t, noisy.box.t - exact.box.t)
    again = noisy_estimate(boxes, "link_door", "open_door", T, 1.0, EstimateNoise(0.02, 10.0), noise_rng(5))
    np.testing.assert_array_equal(again.box.t, noisy.box.t)  # seeded by the episode
    other = noisy_estimate(boxes, "link_door", "open_door", T, 1.0, EstimateNoise(0.02, 10.0), noise_rng(6))
    assert not np.allclose(other.box.t, noisy.box.t)


def test_bad_noise_fails_before_any_work() -> None:
    assert parse_noise("") == EstimateNoise() and parse_noise("0.02,10") == EstimateNoise(0.02, 10.0)
    for bad in ("2cm", "0.02", "0.02,10,3", "-0.01,0", "0,200", "nan,0"):
        with pytest.raises(ValueError, match="estimate-noise"):
            parse_noise(bad)
    from tasks.manipulation import ManipulationBenchmark

    with pytest.raises(ValueError, match="METRES,DEGREES"):
        ManipulationBenchmark(profile="smoke", estimate_noise="2 cm").upstream()
    with pytest.raises(ValueError, match="the oracle's"):
        ManipulationBenchmark(profile="smoke", method="baseline", estimate_noise="0.02,10").upstream()
    exact, noisy = (ManipulationBenchmark(profile="smoke", splits="train", estimate_noise=n) for n in ("", "0.02,10"))
    assert exact.own_params()["estimate_noise"] == [0.0, 0.0] and noisy.own_params()["estimate_noise"] == [0.02, 10]
    assert ManipulationBenchmark(profile="smoke", estimate_noise="0.020,10.0").own_params() == {
        **ManipulationBenchmark(profile="smoke", estimate_noise="0.02,10").own_params()}


def test_the_tolerance_report_counts_each_cell_and_plots_each_axis() -> None:
    from pipeline.report.tolerance_report import grid_cells, success_by_cell, tolerance_figure, tolerance_markdown

    cells = grid_cells(["0,0", "0.02,0", "0,10", "0.02,10"])
    assert cells == [(0.0, 0.0), (0.02, 0.0), (0.0, 10.0), (0.02, 10.0)]
    wins = {(0.0, 0.0): [1, 1, 1, 1], (0.02, 0.0): [1, 0, 0, 1], (0.0, 10.0): [1, 1, 0, 0], (0.02, 10.0): [0, 0, 0, 1]}
    task = np.array(["open_door", "open_door", "open_drawer", "press_button"])
    counts = success_by_cell({c: {"task": task, "success": np.array(wins[c], bool)} for c in cells})
    assert counts[(0.02, 0.0)]["open_door"] == (1, 2) and counts[(0.02, 10.0)]["press_button"] == (1, 1)
    assert counts[(0.0, 10.0)]["manipulate_handle"] == (0, 0)
    md = tolerance_markdown(counts)
    assert "| exact | 2 cm | 10° | 2 cm + 10° |" in md and "| Door | 2/2 | 1/2 | 2/2 | 0/2 |" in md
    assert "| Handle | – | – | – | – |" in md
    fig = tolerance_figure(counts)
    left, right = fig.axes[:2]
    door = next(ln for ln in left.get_lines() if ln.get_label() == "Door")
    np.testing.assert_allclose(door.get_xdata(), [0.0, 2.0])  # translation only, in cm
    np.testing.assert_allclose(door.get_ydata(), [1.0, 0.5])
    door_r = next(ln for ln in right.get_lines() if ln.get_label() == "Door")
    np.testing.assert_allclose(door_r.get_xdata(), [0.0, 10.0])
    np.testing.assert_allclose(door_r.get_ydata(), [1.0, 1.0])
    assert len(right.collections) == 3  # the combined cell: a marker per task with episodes
