"""The manipulation candidates (`pipeline.manipulation.candidates.candidates`): drawn by seed per task and split,
independent of the assets order."""

from __future__ import annotations

import numpy as np

from pipeline.manipulation.candidates import candidates
from pipeline.manipulation.task_spec import task_spec


def _table(order: np.ndarray) -> tuple[np.ndarray, ...]:
    """12 objects (8 intra_test, 4 outer_test), each with two drawers and a door, listed in `order`."""
    oid = np.array([f"Obj-{i:02d}" for i in range(12)])[order]
    split = np.array(["intra_test"] * 8 + ["outer_test"] * 4)[order]
    path = np.array([f"/assets/{o}" for o in oid])
    po = np.repeat(np.arange(12), 3)
    drawer, door = task_spec("open_drawer").part_class, task_spec("open_door").part_class
    pc = np.tile([drawer, drawer, door], 12)
    pl = np.array([f"{o}/link_{k}" for o in oid for k in range(3)])
    return oid, split, path, po, pc, pl


def test_candidates_are_drawn_by_seed_not_taken_in_assets_order() -> None:
    splits = ["intra_test", "outer_test"]
    first = candidates(*_table(np.arange(12)), splits, 3, root_seed=7)
    shuffled = candidates(*_table(np.random.default_rng(0).permutation(12)), splits, 3, root_seed=7)
    assert first == shuffled  # the assets order does not decide
    drawers = [c for c in first if c[0] == "open_drawer"]
    assert [c[1] for c in drawers] == ["intra_test"] * 3 + ["outer_test"] * 3
    assert all(c[4].startswith(c[2]) and c[4][-1] in "01" for c in drawers)  # one of the object's own drawers
    assert all(c[4].endswith("link_2") for c in first if c[0] == "open_door")
    draws = {frozenset(c[2] for c in candidates(*_table(np.arange(12)), splits, 3, root_seed=s)
                       if c[0] == "open_drawer" and c[1] == "intra_test") for s in range(6)}
    assert len(draws) > 1  # the root seed changes the draw
    parts = {c[4] for s in range(12) for c in candidates(*_table(np.arange(12)), ["outer_test"], 4, root_seed=s)
             if c[0] == "open_drawer"}
    assert any(p.endswith("link_0") for p in parts) and any(p.endswith("link_1") for p in parts)  # the part too
    assert len(candidates(*_table(np.arange(12)), ["outer_test"], 9, root_seed=7)) == 8  # 4 drawers + 4 doors
