"""Why a perception episode missed (issue 22): the target choice names what the network predicted instead, and the
report counts the misses by kind."""

from __future__ import annotations

import numpy as np

from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.perception_loop import MAX_TARGET_DISTANCE, choose_target
from pipeline.manipulation.placement import reach_point
from pipeline.manipulation.targets import Box, PartEstimate, PerceptionMiss
from pipeline.report.manipulation_report import perception_table_markdown

DRAWER, DOOR, HANDLE = (PART_BY_NAME[n].id for n in ("slider_drawer", "hinge_door", "line_fixed_handle"))


def _box(t: tuple[float, float, float], size: tuple[float, float, float] = (0.3, 0.4, 0.15)) -> Box:
    """A drawer-like box facing the arm (part x towards -x of the world, z up)."""
    R = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    return Box(R, np.asarray(t, np.float64), np.asarray(size, np.float64))


def test_a_miss_names_the_classes_predicted_when_the_tasks_class_is_absent() -> None:
    boxes = [(DOOR, 0.9, _box((0.6, 0.0, 0.4))), (HANDLE, 0.5, _box((0.5, 0.0, 0.4), (0.02, 0.1, 0.02))),
             (DOOR, 0.4, _box((0.6, 0.3, 0.4)))]
    got = choose_target(boxes, "open_drawer")
    assert isinstance(got, PerceptionMiss)
    assert got.reason == "no slider_drawer among 3 instances (1 line_fixed_handle, 2 hinge_door)"
    assert choose_target([], "open_drawer") == PerceptionMiss("no slider_drawer among 0 instances")


def test_a_miss_gives_the_nearest_distance_and_a_near_one_is_the_target() -> None:
    near = reach_point("open_drawer", np.array([1.0, 0.0, 0.0]))
    far = near + np.array([0.0, MAX_TARGET_DISTANCE + 0.3, 0.0])
    got = choose_target([(DRAWER, 0.8, _box(tuple(far)))], "open_drawer")
    assert isinstance(got, PerceptionMiss) and got.reason.startswith("nearest of 1 slider_drawer ")
    d = float(got.reason.split()[4])
    assert MAX_TARGET_DISTANCE < d < MAX_TARGET_DISTANCE + 0.6 and "limit 0.45 m" in got.reason
    hit = choose_target([(DRAWER, 0.8, _box(tuple(far))), (DRAWER, 0.3, _box(tuple(near)))], "open_drawer")
    assert isinstance(hit, PartEstimate) and np.allclose(hit.box.t, near)


def test_the_perception_table_counts_misses_by_kind_and_the_median_offset() -> None:
    text = np.dtypes.StringDType()  # what a store's str arrays read as
    cols = {"task": np.array(["open_drawer"] * 4 + ["open_door"], dtype=text),
            "failure": np.array(["perception miss", "perception miss", "no grasp", "", "perception miss"], dtype=text),
            "detail": np.array(["no slider_drawer among 2 instances (2 hinge_door)",
                                "nearest of 1 slider_drawer 0.71 m from the reach point (limit 0.45 m)", "", "",
                                "no hinge_door among 0 instances"], dtype=text),
            "estimate_offset": np.array([np.nan, np.nan, 0.05, 0.01, np.nan])}
    lines = perception_table_markdown({"baseline": cols}).splitlines()
    assert "| baseline | open_drawer | 4 | 2 | 3.0 | 1 | 1 |" in lines
    assert "| baseline | open_door | 1 | 0 | – | 1 | 0 |" in lines
