"""The registered task specs (`pipeline.manipulation.task_spec`): one per task, read by the candidates; an unknown
or twice-registered task is a clear error."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.manipulation import task_spec as ts
from pipeline.manipulation.candidates import candidates


def test_the_four_tasks_are_registered_with_their_part_classes() -> None:
    assert list(ts.TASK_SPECS) == ["open_drawer", "open_door", "manipulate_handle", "press_button"]
    assert ts.task_spec("open_door").max_swing_radius == 0.5 and ts.task_spec("open_drawer").handles
    with pytest.raises(ValueError, match="unknown task 'open_window'.*open_drawer"):
        ts.task_spec("open_window")
    with pytest.raises(ValueError, match="already registered"):
        ts.register_task(ts.task_spec("press_button"))


def test_a_registered_task_gets_candidates(monkeypatch: pytest.MonkeyPatch) -> None:
    """A new spec (a lid task) is all it takes for the candidates to draw its objects."""
    from pipeline.assets.taxonomy import PART_BY_NAME

    lid, door = PART_BY_NAME["hinge_lid"].id, PART_BY_NAME["hinge_door"].id
    monkeypatch.setitem(ts.TASK_SPECS, "open_lid", replace(ts.task_spec("open_door"), name="open_lid",
                                                           part_class=lid))  # removed again after the test
    oid, split, path = np.array(["a", "b"]), np.array(["train", "train"]), np.array(["/a", "/b"])
    po, pc, pl = np.array([0, 1]), np.array([lid, door]), np.array(["link_1", "link_2"])
    got = candidates(oid, split, path, po, pc, pl, ["train"], 4, 0)
    assert ("open_lid", "train", "a", "/a", "link_1") in got and ("open_door", "train", "b", "/b", "link_2") in got
