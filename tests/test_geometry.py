"""Geometry kernels against slow references and against SAPIEN itself."""

from __future__ import annotations

from pathlib import Path

import fpsample
import numpy as np
import pytest

from pipeline.assets import sim_checks
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.geometry.boxes import box_corners, box_pose, points_in_box
from pipeline.geometry.camera import GL_TO_CV, backproject, backproject_reference, intrinsics, look_at
from pipeline.geometry.fps import fps, fps_reference, tree_order
from pipeline.geometry.kinematics import link_poses
from pipeline.geometry.npcs import npcs, npcs_to_points
from pipeline.render.scene import get_camera, get_scene, load_articulation, remove_articulation
from pipeline.render.views import capture


def test_backproject_matches_per_pixel_loop() -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 3.0, size=(12, 17)) * (rng.uniform(size=(12, 17)) > 0.3)
    K = intrinsics(17, 12, 35.0)
    np.testing.assert_allclose(backproject(depth, K), backproject_reference(depth, K), atol=1e-12)
    with pytest.raises(ValueError):
        backproject(depth[None], K)


def test_backproject_matches_sapien_position_in_world(tmp_path: Path) -> None:
    """Our depth + K + cam2world reproduce SAPIEN's own Position buffer (OpenGL camera frame) within 0.01 mm."""
    folder = write_generated("Microwave", "m", 4, tmp_path / "m")
    art = load_articulation(str(folder / "mobility_annotation_gapartnet.urdf"))
    try:
        cam = get_camera(160, 160, 35.0)
        T = look_at(np.array([-1.1, 0.35, 0.55]), np.zeros(3))
        ids = {lk.entity.per_scene_id: i for i, lk in enumerate(art.links)}
        cap = capture(cam, T, ids)
        pos = cam.get_picture("Position")
        model = np.asarray(cam.get_model_matrix(), dtype=np.float64)
    finally:
        remove_articulation(art)
    fg = pos[..., 3] < 1
    assert fg.sum() > 1000 and np.array_equal(fg, cap.depth > 0)
    sapien_world = pos[..., :3].astype(np.float64) @ model[:3, :3].T + model[:3, 3]
    ours = backproject(cap.depth, intrinsics(160, 160, 35.0)) @ T[:3, :3].T + T[:3, 3]
    assert np.abs(sapien_world[fg] - ours[fg]).max() < 1e-5
    # and our cam2world is SAPIEN's model matrix with the OpenGL -> OpenCV axis flip
    np.testing.assert_allclose(model[:3, :3] @ GL_TO_CV, T[:3, :3], atol=1e-6)
    assert get_scene() is cam.entity.scene


@pytest.mark.parametrize("seed", range(6))
def test_fps_equals_naive_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_pts = int(rng.integers(100, 6000))
    pts = (rng.normal(size=(n_pts, 3)) * rng.uniform(0.05, 2.0, size=3)).astype(np.float32)
    n = int(rng.integers(2, min(400, n_pts)))
    start = int(rng.integers(n_pts))
    np.testing.assert_array_equal(fps(pts, n, start), fps_reference(pts, n, start))


def test_fps_start_and_errors() -> None:
    pts = np.random.default_rng(1).random((500, 3))
    assert fps(pts, 10, start=123)[0] == 123
    assert list(fps(pts, 1, start=7)) == [7]
    with pytest.raises(ValueError):
        fps(pts, 501)
    with pytest.raises(ValueError):
        fps(pts, 5, start=500)
    bad = pts.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError):
        fps(bad, 5)


def test_tree_order_is_fpsample_start_semantics() -> None:
    """fpsample reads start_idx in its kd-tree order; tree_order reproduces that order exactly."""
    pts = np.random.default_rng(2).random((20000, 3)).astype(np.float32)
    order = tree_order(pts, 7)
    assert sorted(order.tolist()) == list(range(20000))
    for j in (0, 1, 777, 19999):
        assert int(fpsample.bucket_fps_kdline_sampling(pts, 1, h=7, start_idx=j)[0]) == int(order[j])


def test_npcs_roundtrip_and_range() -> None:
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    R = Rotation.random(random_state=4).as_matrix()
    t, S = rng.normal(size=3), rng.uniform(0.05, 1.0, size=3)
    local = rng.uniform(-0.5, 0.5, size=(1000, 3)) * S
    pts = local @ R.T + t
    c = npcs(pts, R, t, S)
    assert np.abs(c).max() <= 0.5
    np.testing.assert_allclose(npcs_to_points(c, R, t, S), pts, atol=1e-12)
    assert points_in_box(pts, R, t, S).all()
    R2, t2, S2 = box_pose(box_corners(R, t, S))
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-12)
    np.testing.assert_allclose(S2, S, atol=1e-12)


def test_forward_kinematics_matches_sapien(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    for cat in ("StorageFurniture", "Safe", "KitchenPot", "Printer"):
        folder = write_generated(cat, "x", 9, tmp_path / cat)
        info = read_object(folder)
        art = sim_checks.load_articulation(folder)
        joints = art.get_active_joints()
        lo_hi = np.array([j.limit[0] for j in joints])
        q = rng.uniform(lo_hi[:, 0], lo_hi[:, 1])
        sapien_poses = sim_checks.link_poses(art, q)
        ours = link_poses(info, {j.name: float(np.float32(v)) for j, v in zip(joints, q, strict=True)})
        for name, T in sapien_poses.items():
            np.testing.assert_allclose(ours[name], T, atol=1e-5, err_msg=f"{cat}/{name}")
        remove_articulation(art)


def test_public_functions_of_the_geometry_package() -> None:
    import pipeline.geometry as g

    depth = np.ones((4, 5))
    assert g.backproject(depth, intrinsics(5, 4, 35.0)).shape == (4, 5, 3)
    pts = np.random.default_rng(0).random((50, 3))
    assert g.fps(pts, 5).dtype == np.int64 and g.fps(pts, 5, start=3)[0] == 3
    for n_pts in (2, 3, 7, 50, 129):  # small clouds too (fpsample needs 2**height <= N)
        small = np.random.default_rng(n_pts).random((n_pts, 3))
        np.testing.assert_array_equal(g.fps(small, n_pts, start=1), fps_reference(small, n_pts, start=1))
    assert g.npcs(pts, np.eye(3), np.zeros(3), np.ones(3)).shape == (50, 3)
