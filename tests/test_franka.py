"""The Franka Panda in the real SAPIEN physics (`pipeline.sim.franka`): IK reaches targets, the PD drives track
them with gravity compensated, the gripper closes."""

from __future__ import annotations

import numpy as np
import pytest
import sapien

from pipeline.sim import franka
from pipeline.sim.franka import ARM_DOF, CONTROL_HZ, GRIPPER_OPEN, REST_QPOS, SIM_HZ, Franka, panda_urdf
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


def test_rotation_error_is_the_axis_angle_between_rotations() -> None:
    from scipy.spatial.transform import Rotation

    from pipeline.sim.franka import rotation_error

    rng = np.random.default_rng(1)
    mats = list(Rotation.random(200, random_state=rng).as_matrix())
    mats.append(Rotation.from_rotvec([0.0, np.pi - 1e-9, 0.0]).as_matrix())  # the near-pi branch
    for A, B in zip(mats, mats[::-1], strict=True):
        w = rotation_error(A, B)
        np.testing.assert_allclose(Rotation.from_rotvec(w).as_matrix(), A @ B.T, atol=1e-6)
        assert np.linalg.norm(w) <= np.pi + 1e-9


def test_ik_keeps_the_joint_limits_where_pinocchio_does_not(arm: Franka) -> None:
    """A level hand pointing away from the base, 0.65 m up: SAPIEN's Pinocchio IK (no limits) answers with a
    wrist beyond joint 5's limit, which the drives cannot reach; `ik_goals` finds joints within the limits, and
    the drives take the TCP there from the folded rest pose."""
    from pipeline.manipulation.policies import pose, tcp_frame

    target = pose(tcp_frame(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])), np.array([0.55, 0.0, 0.35]))
    base = arm.robot.get_root_pose()
    q, _, _ = arm.model.compute_inverse_kinematics(arm.tcp, base.inv() * sapien.Pose(target),
                                                   initial_qpos=arm.qpos, active_qmask=[1] * 7 + [0, 0])
    assert not arm.within_limits(np.asarray(q))  # the trap this IK avoids
    target[2, 3] = 0.65
    goal = next(iter(arm.ik_goals(target, 1e-3)), None)
    assert goal is not None and arm.within_limits(goal.qpos) and goal.error < 1e-3
    np.testing.assert_allclose(arm.tcp_at(goal.qpos)[:3, 3], target[:3, 3], atol=1e-3)
    q0 = arm.qpos
    for k in range(1, 2 * CONTROL_HZ + 1):  # joint-space interpolation, then a second at the goal
        arm.set_targets(q0 + min(1.0, k / CONTROL_HZ) * (goal.qpos - q0))
        arm.control_step()
    assert np.linalg.norm(arm.tcp_pose().p - target[:3, 3]) < 0.01
    low = target.copy()
    low[2, 3] = 0.35
    assert arm.within_limits(arm.ik(low, initial=np.asarray(q)).qpos)  # from Pinocchio's answer: back inside


def test_the_exact_jacobian_matches_central_differences(arm: Franka) -> None:
    """`Franka.jacobian` (Pinocchio's body Jacobian carried into the world) against its slow reference at poses
    across the workspace: the linear rows are the TCP's velocity, the angular rows unit joint axes."""
    rng = np.random.default_rng(0)
    lim = arm.arm_limits
    for _ in range(5):
        q = REST_QPOS.copy()
        q[:ARM_DOF] = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.uniform(0.2, 0.8, ARM_DOF)
        J, ref = arm.jacobian(q), arm.jacobian_reference(q)
        assert J.shape == (6, ARM_DOF)
        np.testing.assert_allclose(J, ref, atol=2e-4)
        np.testing.assert_allclose(np.linalg.norm(J[3:], axis=0), 1.0, atol=1e-6)  # revolute joints


def _arm_picture() -> tuple[np.ndarray, list[list[int]], np.ndarray]:
    """A 160-px depth picture (H,W) of the Panda alone (drawn as `franka.LIGHT_VISUALS` says), each link's collision
    groups, and its joints after a second driven towards a bent pose with the fingers closing."""
    from pipeline.geometry.camera import look_at
    from pipeline.render.views import capture

    scene = new_scene(1.0 / SIM_HZ)
    arm = Franka(scene)
    groups = [list(s.get_collision_groups()) for link in arm.robot.get_links() for s in link.collision_shapes]
    cam = scene.add_camera("look", 160, 160, np.radians(60.0), 0.01, 10.0)
    T = look_at(np.array([1.2, -0.9, 0.7]), np.array([0.1, 0.0, 0.4]))
    depth = capture(cam, T, {}).depth.copy()
    arm.set_targets(np.asarray(REST_QPOS) + np.array([0.4, 0.5, -0.3, -0.6, 0.2, 0.5, -0.4, 0.0, 0.0]))
    arm.set_gripper(0.0)
    for _ in range(CONTROL_HZ):
        arm.control_step()
    return depth, groups, arm.qpos


def test_the_arm_is_drawn_with_its_collision_meshes_and_moves_as_the_urdf_says(monkeypatch: pytest.MonkeyPatch
                                                                                ) -> None:
    """`LIGHT_VISUALS` swaps what the cameras see, nothing else: the links' render meshes are their collision STL
    files (the fingers keep theirs), the outline in a picture is the glTF meshes' within a few pixels, and the
    physics (collision shapes, the SRDF's collision-free pairs, the drives) gives the same joints to the bit."""
    scene = new_scene(1.0 / SIM_HZ, lights=False)
    drawn = {link.name: [s.filename for s in link.entity.find_component_by_type(
        sapien.render.RenderBodyComponent).render_shapes]
        for link in Franka(scene).robot.get_links()
        if link.entity.find_component_by_type(sapien.render.RenderBodyComponent) is not None}
    assert all(f.endswith(f"collision/{n.removeprefix('panda_')}.stl")
               for n, files in drawn.items() if n != "panda_leftfinger" and n != "panda_rightfinger" for f in files)
    assert drawn["panda_leftfinger"][0].endswith("visual/finger.glb") and len(drawn) == 11
    light, light_groups, light_q = _arm_picture()
    monkeypatch.setattr(franka, "LIGHT_VISUALS", ())  # every link with its glTF meshes
    full, full_groups, full_q = _arm_picture()
    assert light_groups == full_groups and any(g[2] for g in full_groups), "the SRDF's pairs are loaded"
    assert np.array_equal(light_q, full_q)
    a, b = light > 0, full > 0
    assert b.sum() > 1000 and (a & b).sum() / (a | b).sum() > 0.85, ((a & b).sum(), (a | b).sum())


def test_the_planar_table_is_computed_once_per_base_pose(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every episode and trial builds its own arm: the planar IK seeds' table is computed once per process for a base
    pose (the same values as computing it afresh), and again for another base pose."""
    monkeypatch.setattr(franka, "_PLANAR_TABLES", {})
    computed: list[object] = []
    reference = Franka.planar_table_reference

    def counted(self: Franka) -> np.ndarray:
        computed.append(self)
        return reference(self)

    monkeypatch.setattr(Franka, "planar_table_reference", counted)
    first, second = Franka(new_scene(1.0 / SIM_HZ, lights=False)), Franka(new_scene(1.0 / SIM_HZ, lights=False))
    target = first.tcp_at(np.array([0.3, -0.5, 0.0, -2.2, 0.0, 1.9, 0.785, GRIPPER_OPEN, GRIPPER_OPEN]))
    seeds = first.planar_seeds(target)
    assert len(computed) == 1
    for a, b in zip(second.planar_seeds(target), seeds, strict=True):  # the other arm reuses the table
        np.testing.assert_array_equal(a, b)
    assert len(computed) == 1
    np.testing.assert_array_equal(second._planar_table(), reference(second))
    with pytest.raises(ValueError):
        second._planar_table()[0, 0] = 0.0  # read-only: one arm cannot change another's
    moved = Franka(new_scene(1.0 / SIM_HZ, lights=False), sapien.Pose([0.1, 0.0, 0.0]))
    moved.planar_seeds(target)
    assert len(computed) == 2
