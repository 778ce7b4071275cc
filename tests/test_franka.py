"""The Franka Panda in the real SAPIEN physics (`pipeline.sim.franka`): IK reaches targets, the PD drives track
them with gravity compensated, the gripper closes."""

from __future__ import annotations

import numpy as np
import pytest
import sapien

from pipeline.sim.franka import CONTROL_HZ, GRIPPER_OPEN, SIM_HZ, Franka, panda_urdf
from pipeline.sim.sapien_scene import new_scene


@pytest.fixture()
def arm() -> Franka:
    scene = new_scene(1.0 / SIM_HZ, lights=False)
    scene.add_ground(0.0)
    return Franka(scene)


def test_the_urdf_comes_from_the_mani_skill_package() -> None:
    path = panda_urdf()
    assert path.is_file() and "mani_skill" in str(path) and path.parent.name == "panda"


def test_ik_reaches_targets_and_the_drives_track_them(arm: Franka) -> None:
    start = arm.tcp_pose()
    rng = np.random.default_rng(0)
    for _ in range(3):
        target = sapien.Pose(start.p + rng.uniform([-0.1, -0.15, -0.15], [0.15, 0.15, 0.05]), start.q)
        sol = arm.ik(target)
        assert sol.ok and sol.error < 1e-3
        arm.set_targets(sol.qpos)
        for _ in range(2 * CONTROL_HZ):  # two seconds
            arm.control_step()
        reached = arm.tcp_pose().p
        assert np.linalg.norm(reached - target.p) < 0.01, (reached, target.p)
    # without the drives' targets changing, the arm holds its pose against gravity (settling by a few mrad)
    before = arm.qpos.copy()
    for _ in range(CONTROL_HZ):
        arm.control_step()
    assert np.abs(arm.qpos - before).max() < 5e-3
    assert np.linalg.norm(arm.tcp_pose().p - reached) < 2e-3


def test_the_gripper_closes_and_opens(arm: Franka) -> None:
    arm.set_gripper(0.0)
    for _ in range(CONTROL_HZ):
        arm.control_step()
    assert arm.qpos[7:].max() < 0.002
    arm.set_gripper(GRIPPER_OPEN)
    for _ in range(CONTROL_HZ):
        arm.control_step()
    assert arm.qpos[7:].min() > GRIPPER_OPEN - 0.002


def test_a_far_target_is_reported_not_reached(arm: Franka) -> None:
    far = sapien.Pose([3.0, 0.0, 0.5], arm.tcp_pose().q)
    assert not arm.ik(far).ok
