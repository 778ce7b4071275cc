"""Estimates refined by the observed points (`pipeline.manipulation.observed`): a box turned and shifted off its
part comes back onto the face the camera saw, and the observation's pixels become each link's world points."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.geometry.camera import intrinsics
from pipeline.manipulation.episode_scene import Observation
from pipeline.manipulation.estimate_noise import EstimateNoise, perturb_box
from pipeline.manipulation.observed import link_points, refine
from pipeline.manipulation.targets import Box


def _face_points(box: Box, axis: int, n: int = 400, seed: int = 0) -> np.ndarray:
    """n points on the box's outer face along +axis (world metres)."""
    rng = np.random.default_rng(seed)
    local = (rng.random((n, 3)) - 0.5) * box.size
    local[:, axis] = box.size[axis] / 2
    return local @ box.R.T + box.t


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1, 1))))


@pytest.mark.parametrize("size, small", [((0.4, 0.6, 0.02), False), ((0.03, 0.03, 0.008), True)])
def test_a_noisy_box_comes_back_onto_the_observed_face(size: tuple[float, float, float], small: bool) -> None:
    """A door (40 × 60 cm, standing, facing −x towards the arm) and a 3 cm button: moved 2 cm and turned 10°, then
    refined by the points of the true face: its outward axis is the face normal, its upright axis vertical, its
    outer face on the points, and the small part (only) centred on them."""
    R = Rotation.from_euler("y", -90, degrees=True).as_matrix() @ Rotation.from_euler("z", 90, degrees=True).as_matrix()
    true = Box(R, np.array([0.6, 0.1, 0.5]), np.array(size))
    assert abs(true.R[:, 2] @ [-1, 0, 0]) > 0.99  # +z faces the arm
    pts = _face_points(true, 2)
    for seed in range(5):
        noisy = perturb_box(Box(true.R, true.t, true.size, pts), EstimateNoise(0.02, 10.0), np.random.default_rng(seed))
        fixed = refine(noisy, noisy.R[:, 2])
        assert _angle(fixed.R[:, 2], true.R[:, 2]) < 0.5  # the face normal
        up = max(range(3), key=lambda k: abs(fixed.R[:, k] @ [0, 0, 1]))
        assert abs(fixed.R[:, up] @ [0, 0, 1]) > 0.9999  # snapped upright
        face = (fixed.t + fixed.R[:, 2] * size[2] / 2 - true.t) @ true.R[:, 2] - size[2] / 2
        assert abs(face) < 2e-3  # its outer face on the observed surface
        across = fixed.t - true.t - ((fixed.t - true.t) @ true.R[:, 2]) * true.R[:, 2]
        assert (np.linalg.norm(across) < 3e-3) == small or np.linalg.norm(noisy.t - true.t) < 3e-3
    assert refine(Box(true.R, true.t, true.size, pts[:3]), true.R[:, 2]).t is true.t  # too few points: as it was
    assert refine(Box(true.R, true.t, true.size), true.R[:, 2]).t is true.t


def test_the_box_axes_keep_their_meaning() -> None:
    """Refining turns the box; it never flips or swaps its axes (the joint recipes read them)."""
    true = Box(np.eye(3), np.zeros(3), np.array([0.3, 0.5, 0.02]))
    pts = _face_points(true, 2)
    fixed = refine(perturb_box(Box(true.R, true.t, true.size, pts), EstimateNoise(0.0, 10.0),
                               np.random.default_rng(1)), np.array([0.0, 0.0, -1.0]))  # asked from the other side
    assert np.all(np.diag(fixed.R) > 0.95) and np.isclose(np.linalg.det(fixed.R), 1.0)


def test_link_points_are_the_pixels_of_each_link_in_the_world() -> None:
    K = intrinsics(8, 8, 60.0)
    depth = np.zeros((8, 8), np.float32)
    seg = np.full((8, 8), -1, np.int16)
    depth[2:4, 2:4], seg[2:4, 2:4] = 1.0, 1
    depth[5, 5], seg[5, 5] = 2.0, 0
    seg[0, 0] = 0  # no depth: not a point
    cam2world = np.eye(4)
    cam2world[:3, 3] = [0.0, 0.0, 1.0]
    obs = Observation(np.zeros((8, 8, 3), np.uint8), depth, seg, K, cam2world)
    pts = link_points(obs, ["base", "link_1"])
    assert pts["link_1"].shape == (4, 3) and pts["base"].shape == (1, 3)
    np.testing.assert_allclose(pts["link_1"][:, 2], 2.0)  # depth 1 in front of a camera at z = 1
    np.testing.assert_allclose(pts["base"][0], [(5.5 - 4) / K[0, 0] * 2, (5.5 - 4) / K[1, 1] * 2, 3.0])


def test_a_hinge_handles_bar_is_found_in_its_points() -> None:
    """A U-shaped hinge handle (a 20 cm bar on two 8 cm legs, in the box's x-z plane; bar along x at the +z face):
    the box turned by 10° and shifted 2 cm comes back with x along the bar, y normal to the handle's plane, and the
    bar's top at the box's +z face."""
    from pipeline.manipulation.observed import refine_bar

    rng = np.random.default_rng(0)
    true = Box(np.eye(3), np.array([0.5, 0.0, 0.3]), np.array([0.2, 0.012, 0.08]))
    bar = np.column_stack([rng.uniform(-0.1, 0.1, 300), rng.uniform(-0.003, 0.003, 300), np.full(300, 0.034)])
    legs = np.column_stack([rng.choice([-0.1, 0.1], 200), rng.uniform(-0.003, 0.003, 200), rng.uniform(-0.04, 0.03,
                                                                                                          200)])
    pts = np.vstack([bar, legs]) + true.t
    for seed in range(4):
        noisy = perturb_box(Box(true.R, true.t, true.size, pts), EstimateNoise(0.02, 10.0), np.random.default_rng(seed))
        fixed = refine_bar(noisy)
        assert abs(fixed.R[:, 0] @ true.R[:, 0]) > np.cos(np.radians(1.5))  # along the bar
        assert abs(fixed.R[:, 1] @ true.R[:, 1]) > np.cos(np.radians(1.5))  # normal to the plane
        top = fixed.t + fixed.R[:, 2] * fixed.size[2] / 2
        assert abs((top - true.t) @ true.R[:, 2] - 0.034) < 0.004  # its +z face at the bar's observed top
        grip = fixed.t + fixed.R[:, 2] * (fixed.size[2] / 2 - 0.005)
        off = grip - (true.t + np.array([0.0, 0.0, 0.029]))
        assert np.linalg.norm(off - (off @ true.R[:, 0]) * true.R[:, 0]) < 0.012  # over the bar, within BAR_ACROSS


def test_a_handle_is_turned_onto_its_parts_axes() -> None:
    """A handle box turned 10° off the drawer front it is mounted on (its axes in another order than the part's)
    gets the part's axes back, signed as its own; its centre and size stay. One 30° off, beyond the snap, stays."""
    from pipeline.manipulation.observed import VERTICAL_SNAP, align_to

    part = Rotation.from_euler("z", 35, degrees=True).as_matrix()
    own = part[:, [1, 2, 0]] * np.array([1.0, -1.0, 1.0])
    own[:, 2] = np.cross(own[:, 0], own[:, 1])  # a rotation: the part's axes permuted and signed
    for deg, snaps in ((10.0, True), (30.0, False)):
        off = Rotation.from_rotvec(np.radians(deg) * np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93]))
        h = Box(off.as_matrix() @ own, np.array([0.5, 0.1, 0.4]), np.array([0.2, 0.02, 0.03]))
        got = align_to(h, part)
        assert (np.degrees(VERTICAL_SNAP) >= deg) == snaps
        np.testing.assert_allclose(got.R, own if snaps else h.R, atol=1e-12)
        assert np.array_equal(got.t, h.t) and np.array_equal(got.size, h.size)


def _bail_points(rng: np.random.Generator, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N,3) world points of a bail (a 30 cm bar on two 18 cm legs, pivots at the box's -z face; the box's x
    along the bar, z from the pivots to the bar), box frame R, t."""
    bar = np.column_stack([rng.uniform(-0.15, 0.15, 400), rng.uniform(-0.004, 0.004, 400), np.full(400, 0.09)])
    legs = np.column_stack([rng.choice([-0.15, 0.15], 300), rng.uniform(-0.004, 0.004, 300),
                            rng.uniform(-0.09, 0.09, 300)])
    return np.vstack([bar, legs]) @ R.T + t


def test_a_bail_whose_bar_and_legs_were_swapped_gets_its_axes_from_its_shape() -> None:
    """The NPCS of a U can swap bar and legs: estimates turned 90° about the handle's normal (x along the legs), 180°
    about it (z towards the pivots) or 180° about z (the class's symmetry: x and y reversed) all come back with x along the bar (signed so the upright
    is a turn of less than π) and z from the pivots to the bar, and the pivot line (the joint) at the legs' ends.
    Catches: the open side not found (z the wrong way), the bar taken as the shorter side, no sign rule."""
    from pipeline.assets.recipes import joint_from_box
    from pipeline.manipulation.observed import refine_bar, u_frame
    from pipeline.manipulation.policies import upright_angle

    rng = np.random.default_rng(5)
    lying = Rotation.from_rotvec([-1.7, 0.0, 0.0]).as_matrix()  # lying on one side, the bar below its pivots
    t = np.array([0.5, 0.0, 0.4])
    pts = _bail_points(rng, lying, t)
    true = Box(lying, t, np.array([0.31, 0.008, 0.19]), pts)
    assert upright_angle(true, true.R[:, 0]) < np.pi
    turns = [Rotation.from_rotvec(a * lying[:, 1]).as_matrix() for a in (np.pi / 2, np.pi, -np.pi / 2)]
    turns.append(Rotation.from_rotvec(np.pi * lying[:, 2]).as_matrix())  # the NPCS symmetry: x and y reversed
    for Q in turns:
        wrong = Q @ lying
        U = u_frame(pts, wrong)
        assert U is not None
        assert U[:, 0] @ lying[:, 0] > np.cos(np.radians(2.0))
        assert U[:, 2] @ lying[:, 2] > np.cos(np.radians(2.0))
        fixed = refine_bar(Box(wrong, t + 0.02, np.array([0.19, 0.02, 0.31]), pts))
        _, axis, origin = joint_from_box(9, fixed.R, fixed.t, fixed.size)
        pivot = t - lying[:, 2] * 0.09
        off = (origin - pivot) - ((origin - pivot) @ lying[:, 0]) * lying[:, 0]
        assert abs(axis @ lying[:, 0]) > np.cos(np.radians(2.0)) and np.linalg.norm(off) < 0.015


def test_points_that_show_no_u_leave_the_handles_axes_alone() -> None:
    """A closed frame lying level (every side full, so no open side; across it no way up) gives no U frame."""
    from pipeline.manipulation.observed import u_frame

    rng = np.random.default_rng(6)
    side = rng.uniform(-0.15, 0.15, 300)
    frame = np.vstack([np.column_stack([side, np.full(300, s * 0.09), np.zeros(300)]) for s in (-1, 1)]
                      + [np.column_stack([np.full(300, s * 0.15), side * 0.6, np.zeros(300)]) for s in (-1, 1)])
    frame[:, 2] += rng.uniform(-0.003, 0.003, len(frame))
    assert u_frame(frame + np.array([0.5, 0.0, 0.4]), np.eye(3)[:, [0, 2, 1]] * np.array([1, -1, 1])) is None
