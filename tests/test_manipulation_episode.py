"""Manipulation episodes in the real SAPIEN physics (`pipeline.manipulation`): the placement rule, the oracle
opening a generated drawer with the Franka Panda, and failures inside an episode (out of reach, a perception miss,
a crash) recorded as the episode's failure reason instead of raised."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pipeline.manipulation.episode as episode_mod
import pipeline.manipulation.placement as placement_mod
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.episode import Episode, run_episode, start_qpos
from pipeline.manipulation.placement import CLEARANCE_X, keep_clear, object_scale, placement, yaw_towards_arm
from pipeline.manipulation.success import judge

DRAWER_TABLE_SEED = 1
"""a generated Table whose drawer the oracle opens (seeds 0, 2, 3 fail: the hand meets the table top)"""


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_generated("Table", "Table-m", DRAWER_TABLE_SEED, tmp_path_factory.mktemp("objects") / "Table-m")


def test_placement_turns_the_part_to_the_arm_and_keeps_the_object_clear() -> None:
    for outward in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-0.6, -0.8, 0.0], [0.3, 0.2, 0.1]):
        T = placement(np.array([0.1, 0.2, 0.3]), np.array(outward), 1.0, np.array([0.6, 0.0, 0.4]))
        d = T[:3, :3] @ np.array(outward)
        assert d[0] < 0 and abs(d[1]) < 1e-9, (outward, d)  # towards the arm at the origin, no sideways part
        np.testing.assert_allclose(T[:3, :3] @ [0.1, 0.2, 0.3] + T[:3, 3], [0.6, 0.0, 0.4], atol=1e-12)
    assert yaw_towards_arm(np.array([0.0, 0.1, 1.0])) == 0.0  # an upward part keeps the object's front
    assert object_scale(np.array([0.5, 0.5, 0.5])) == 1.0 and object_scale(np.array([3.0, 0.0, 4.0])) == 0.4
    pts = np.array([[-0.5, 0.0, 0.0], [0.2, 0.0, 0.0]])
    moved = keep_clear(np.eye(4), pts)
    assert np.isclose((pts + moved[:3, 3])[:, 0].min(), CLEARANCE_X)
    assert np.array_equal(keep_clear(moved, pts), moved)  # already clear: unchanged


def test_the_oracle_opens_a_generated_drawer(table: Path) -> None:
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9
    assert judge(p) == r.outcome  # the flag is the rule applied to the recorded trace
    assert np.all(np.abs(np.diff(p[-20:])) < 1e-3)  # at rest at the end
    assert r.estimate is not None and r.estimate.handle is not None  # it pulled by the handle


def test_the_oracle_presses_a_generated_button(tmp_path: Path) -> None:
    remote = write_generated("Remote", "Remote-m", 0, tmp_path / "Remote-m")
    info = read_object(remote)
    button = next(p.link for p in info.parts if p.cls == "slider_button")
    r = run_episode(Episode(str(remote), button, "press_button", seed=0))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9 and judge(p) == r.outcome
    assert np.nanargmax(p >= 0.9) > 60  # pressed after the transit, by the press motion, not at once


def test_lids_start_open_and_other_parts_closed(tmp_path: Path) -> None:
    info = read_object(write_generated("Laptop", "Laptop-m", 0, tmp_path / "Laptop-m"))
    q = start_qpos(info)
    for part in info.parts:
        j = info.joints.get(part.link)
        if j is None or j.type == "fixed" or j.limit is None:
            continue
        at_end = min(abs(q[j.name] - j.limit[0]), abs(q[j.name] - j.limit[1])) < 1e-9
        assert at_end, (part.cls, q[j.name], j.limit)
        if part.cls == "hinge_lid":  # the screen starts open (its range's far end from closed), keys uncovered
            assert abs(q[j.name]) > 1.0, q[j.name]
    assert any(p.cls == "hinge_lid" for p in info.parts) and PART_BY_NAME["hinge_lid"].id in episode_mod.OPEN_AT_START


def test_an_object_out_of_reach_is_a_failure_reason(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(placement_mod.REACH_POINT, "open_drawer", (2.5, 0.0, 0.35))
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert not r.outcome.success and r.outcome.failure == "unreachable" and r.outcome.steps == 0


def test_a_perception_miss_is_a_failure_reason(table: Path) -> None:
    seen = []

    def blind(obs, ep):  # noqa: ANN001, ANN202 - an estimator that finds nothing
        seen.append(obs.depth.shape)
        return None

    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, image_size=64), blind)
    assert seen == [(64, 64)]  # it was shown the observation
    assert r.outcome.failure == "perception miss" and not r.outcome.success and len(r.progress) == 0


def test_a_crash_inside_an_episode_is_that_episodes_failure(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = episode_mod.EpisodeScene.add_robot
    calls = []

    def physx_error(self):  # noqa: ANN001, ANN202
        calls.append(1)
        real(self)
        raise RuntimeError("PxArticulation: simulated PhysX failure")

    monkeypatch.setattr(episode_mod.EpisodeScene, "add_robot", physx_error)
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert calls == [1] and r.outcome.failure == "simulation error" and not r.outcome.success
    r2 = run_episode(Episode(str(table / "missing"), "link_1", "open_drawer", seed=3))
    assert r2.outcome.failure == "simulation error"  # an unreadable object too: recorded, not raised
