"""Manipulation episodes in the real SAPIEN physics (`pipeline.manipulation`): the placement rule, the oracle
opening a generated drawer with the Franka Panda, and failures inside an episode (out of reach, a perception miss,
a crash) recorded as the episode's failure reason instead of raised."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pipeline.manipulation.episode as episode_mod
from pipeline.assets.generate import write_generated
from pipeline.manipulation.episode import Episode, run_episode
from pipeline.manipulation.placement import CLEARANCE_X, keep_clear, object_scale, placement, yaw_towards_arm
from pipeline.manipulation.success import judge

DRAWER_TABLE_SEED = 1
"""a generated Table whose drawer the oracle opens (seeds 0, 2, 3: the hand meets the table top)"""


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


def test_an_object_out_of_reach_is_a_failure_reason(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(episode_mod.REACH_POINT, "open_drawer", (2.5, 0.0, 0.35))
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
