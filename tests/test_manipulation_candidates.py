"""The manipulation candidates (`pipeline.manipulation.candidates`): drawn by seed per task and split, independent
of the assets order; the other methods get the first ones of the oracle's pool that it completed."""

from __future__ import annotations

import numpy as np

from pipeline.manipulation.candidates import candidates, completed, episodes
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


def test_the_spares_stand_in_for_the_draws_the_oracle_failed() -> None:
    """A pool of 3 + 2 drawer draws per split: the other methods get the first 3 the oracle completed, in draw
    order, and never a spare while a drawn candidate succeeded before it."""
    splits = ["intra_test", "outer_test"]
    pool = [c for c in candidates(*_table(np.arange(12)), splits, 5, root_seed=7) if c[0] == "open_drawer"]
    intra = [c for c in pool if c[1] == "intra_test"]
    outer = [c for c in pool if c[1] == "outer_test"]
    assert len(intra) == 5 and len(outer) == 4  # the outer split has 4 objects only
    failed = {intra[1], outer[0], outer[2]}
    task, oid, link = (np.array([c[k] for c in pool]) for k in (0, 2, 4))
    success = np.array([c not in failed for c in pool])
    placement = np.arange(len(pool) * 16, dtype=np.float64).reshape(-1, 4, 4)
    kept = completed(task, oid, link, success, placement, pool, per_split=3)
    assert list(kept) == [(c[0], c[2], c[4]) for c in (intra[0], intra[2], intra[3], outer[1], outer[3])]
    assert kept[(intra[2][0], intra[2][2], intra[2][4])] == list(placement[2].ravel())  # its own scene
    every = completed(task, oid, link, success, placement)  # without a pool: every success
    assert len(every) == 6
    assert [e[1] for e in episodes(pool, kept, 7)] == [intra[0], intra[2], intra[3], outer[1], outer[3]]
