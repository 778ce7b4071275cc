"""The arm's transit to a plan's ready pose (`pipeline.manipulation.transit`): a joint path at the transit speed,
checked against observed points, around them when the straight path meets them; and an episode's arm starts at
its rest pose and drives there, never teleported."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.assets.generate import write_generated
from pipeline.manipulation import transit
from pipeline.manipulation.episode import REAL, Episode, Seams, run_episode
from pipeline.manipulation.roll_out import kinematic_arm
from pipeline.sim.franka import ARM_DOF, CONTROL_HZ, REST_QPOS
from pipeline.sim.sapien_scene import pose_matrix


def _ready(arm, x: float, y: float, z: float) -> np.ndarray:  # noqa: ANN001
    """(9,) joint positions with the TCP at (x, y, z) pointing down."""
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = (x, y, z)
    res = arm.ik(T, initial=REST_QPOS)
    assert res.ok
    return np.asarray(res.qpos, np.float64)


def test_a_transit_goes_around_points_on_its_straight_path() -> None:
    arm = kinematic_arm()
    q0, q1 = np.array(REST_QPOS, np.float64), _ready(arm, 0.45, -0.45, 0.25)
    straight = transit.transit_path(arm, q0, q1, None)
    np.testing.assert_allclose(straight[-1], q1)
    steps = np.abs(np.diff(np.vstack([q0, straight])[:, :ARM_DOF], axis=0)).max(1)
    assert steps.max() <= transit.JOINT_SPEED / CONTROL_HZ + 1e-9  # no joint faster than the transit speed
    bounds = transit.link_bounds(arm)
    hand = next(i for i, lk in enumerate(arm.links) if lk.name == "panda_hand")

    def blob_at(q: np.ndarray) -> np.ndarray:
        """300 points about where the hand is at joint positions q (9,)."""
        arm.model.compute_forward_kinematics(q)
        centre = pose_matrix(arm.model.get_link_pose(hand))[:3, 3]
        return centre + np.random.default_rng(0).normal(scale=0.02, size=(300, 3))

    n = len(straight)
    blob = next(b for b in (blob_at(straight[k]) for k in range(n // 4, 3 * n // 4))  # where the hand passes,
                if not transit.colliding_links(arm, q1, b, bounds)  # away from the ready pose
                and not transit.colliding_links(arm, q0, b, bounds))  # and the rest pose
    assert any(transit.colliding_links(arm, q, blob, bounds) for q in straight)  # in the straight path's way
    around = transit.transit_path(arm, q0, q1, blob)
    assert around is not None and not np.array_equal(around, straight)
    np.testing.assert_allclose(around[-1], q1)
    assert not any(transit.colliding_links(arm, q, blob, bounds) for q in around)  # clear all the way
    boxed_in = blob_at(q0)  # points about the hand at rest: every path meets them at once
    assert transit.transit_path(arm, q0, q1, boxed_in) is None


def test_an_episode_drives_the_arm_from_its_rest_pose(tmp_path: Path) -> None:
    """The transit starts at the rest pose and ends at the roll-out's ready pose; its steps are the first of the
    episode's trace (the step budget counts them)."""
    folder = write_generated("Remote", "Remote-m", 0, tmp_path / "Remote-m")
    seen: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def spy(arm, q0, q1, points):  # noqa: ANN001, ANN202
        seen.append((np.array(q0), np.array(q1), REAL.transit(arm, q0, q1, points)))
        return seen[-1][2]

    r = run_episode(Episode(str(folder), "link_1", "press_button", seed=0), seams=Seams(transit=spy))
    assert r.outcome.success, r.outcome
    (q0, q1, way), = seen
    np.testing.assert_allclose(q0[:ARM_DOF], REST_QPOS[:ARM_DOF], atol=1e-4)  # from rest, not from the ready pose
    assert len(way) > 10 and r.outcome.steps > len(way)
    np.testing.assert_allclose(way[-1], q1)


def test_the_indexed_collision_check_matches_the_slow_reference() -> None:
    """`Obstacles.colliding` (points indexed once, each link tested against the points near it) gives
    `colliding_links`'s links at every pose: points scattered about the arm's links at random poses, half of them
    within a few millimetres of a link's grown bounds, so that a sphere that did not hold a link's box would miss
    some."""
    arm = kinematic_arm()
    bounds = transit.link_bounds(arm)
    rng = np.random.default_rng(5)
    lim = arm.arm_limits
    poses = [np.concatenate([rng.uniform(lim[:, 0], lim[:, 1]), REST_QPOS[ARM_DOF:]]) for _ in range(12)]
    pts = []
    for q in poses[:4]:
        arm.model.compute_forward_kinematics(q)
        for i, lo, hi in bounds:
            T = pose_matrix(arm.robot.get_root_pose()) @ pose_matrix(arm.model.get_link_pose(i))
            corner = np.where(rng.random((40, 3)) < 0.5, lo - transit.LINK_MARGIN, hi + transit.LINK_MARGIN)
            local = np.vstack([rng.uniform(lo, hi, (40, 3)), corner + rng.normal(scale=0.003, size=(40, 3))])
            pts.append(local @ T[:3, :3].T + T[:3, 3])
    points = np.vstack([*pts, rng.uniform(-1.0, 1.0, (3000, 3))])
    obstacles = transit.Obstacles(points, bounds)
    hits = 0
    for q in poses:
        want = transit.colliding_links(arm, q, points, bounds)
        assert obstacles.colliding(arm, q) == want
        hits += len(want)
    assert 0 < hits < 12 * len(bounds)  # some links hit, some clear
    corners_only = np.vstack([p[40:] for p in pts])  # the grown boxes' corners alone, the farthest from the centres
    near = transit.Obstacles(corners_only, bounds)
    assert all(near.colliding(arm, q) == transit.colliding_links(arm, q, corners_only, bounds) for q in poses[:4])
    assert transit.Obstacles(np.zeros((0, 3)), bounds).colliding(arm, poses[0]) == []
