"""Geometry kernels against slow references and against SAPIEN itself."""

from __future__ import annotations

import ast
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
from pipeline.geometry.kinematics import Joint, JointChain, joint_frame, link_poses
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
    """yourdfpy's forward kinematics (through `link_poses`) equals SAPIEN's link poses to 1e-6 (SAPIEN is float32),
    over revolute (doors, lids, knobs) and prismatic (drawers, buttons, slider lids) joints."""
    rng = np.random.default_rng(5)
    for cat in ("StorageFurniture", "Safe", "KitchenPot", "Printer", "Dishwasher", "Remote", "CoffeeMachine"):
        folder = write_generated(cat, "x", 9, tmp_path / cat)
        info = read_object(folder)
        art = sim_checks.load_articulation(folder)
        joints = art.get_active_joints()
        lo_hi = np.array([j.limit[0] for j in joints])
        q = rng.uniform(lo_hi[:, 0], lo_hi[:, 1])
        sapien_poses = sim_checks.link_poses(art, q)
        ours = link_poses(info, {j.name: float(np.float32(v)) for j, v in zip(joints, q, strict=True)})
        for name, T in sapien_poses.items():
            np.testing.assert_allclose(ours[name], T, atol=1e-6, err_msg=f"{cat}/{name}")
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


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _T(R: np.ndarray, t: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def test_link_poses_of_a_plain_joint_chain_equal_hand_values() -> None:
    """A base, a door turned about a (non-unit) z axis, a drawer in the door sliding along its (non-unit) x, and a
    second root: poses computed by hand."""
    door = Joint("j_door", "revolute", "base", "door", _T(_rz(np.pi / 2), [1.0, 0.0, 0.0]), np.array([0.0, 0.0, 2.0]),
                 (0.0, 2.0))
    drawer = Joint("j_drawer", "prismatic", "door", "drawer", _T(np.eye(3), [0.0, 0.5, 0.0]),
                   np.array([3.0, 0.0, 0.0]), (0.0, 0.4))
    fixed = Joint("j_fixed", "fixed", "drawer", "knob", _T(np.eye(3), [0.1, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]),
                  (0.0, 0.0))
    chain = JointChain(["base", "door", "drawer", "knob", "other_root"],
                       {"door": door, "drawer": drawer, "knob": fixed})
    P = link_poses(chain, {"j_door": np.pi / 2, "j_drawer": 0.2, "j_fixed": 5.0})
    np.testing.assert_array_equal(P["base"], np.eye(4))
    np.testing.assert_array_equal(P["other_root"], np.eye(4))
    # door: origin rotation 90° then the joint's 90° about z: 180° about z, at (1, 0, 0)
    np.testing.assert_allclose(P["door"], _T(_rz(np.pi), [1.0, 0.0, 0.0]), atol=1e-12)
    # drawer: (0, 0.5, 0) + 0.2 along x in the door frame (turned 180°): (1 - 0.2, -0.5, 0)
    np.testing.assert_allclose(P["drawer"], _T(_rz(np.pi), [0.8, -0.5, 0.0]), atol=1e-12)
    np.testing.assert_allclose(P["knob"], _T(_rz(np.pi), [0.7, -0.5, 0.0]), atol=1e-12)
    jt, axis, origin, limits = joint_frame(chain, "drawer", P)
    assert jt == "prismatic" and limits == (0.0, 0.4)
    np.testing.assert_allclose(axis, [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(origin, [1.0, -0.5, 0.0], atol=1e-12)
    jt, axis, origin, _ = joint_frame(chain, "door", P)
    np.testing.assert_allclose(axis, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(origin, [1.0, 0.0, 0.0], atol=1e-12)
    assert joint_frame(chain, "knob", P)[0] == "fixed"
    # missing joints sit at 0: the rest pose is the product of the origins
    rest = link_poses(chain, {})
    np.testing.assert_allclose(rest["drawer"], _T(_rz(np.pi / 2), [0.5, 0.0, 0.0]), atol=1e-12)


def test_link_poses_refuses_malformed_trees() -> None:
    a = Joint("a", "revolute", "l1", "l2", np.eye(4), np.array([0.0, 0.0, 1.0]), (0.0, 1.0))
    b = Joint("b", "revolute", "l2", "l1", np.eye(4), np.array([0.0, 0.0, 1.0]), (0.0, 1.0))
    with pytest.raises(ValueError, match="cycle"):
        link_poses(JointChain(["l1", "l2"], {"l2": a, "l1": b}), {})
    with pytest.raises(ValueError, match="unknown link"):
        link_poses(JointChain(["l2"], {"l2": a}), {})
    bad = Joint("c", "floating", "l1", "l2", np.eye(4), np.array([0.0, 0.0, 1.0]), (0.0, 1.0))
    with pytest.raises(ValueError, match="unsupported joint type"):
        link_poses(JointChain(["l1", "l2"], {"l2": bad}), {})
    zero = Joint("z", "prismatic", "l1", "l2", np.eye(4), np.zeros(3), (0.0, 1.0))
    with pytest.raises(ValueError, match="zero axis"):
        link_poses(JointChain(["l1", "l2"], {"l2": zero}), {})
    with pytest.raises(ValueError, match="not finite"):
        link_poses(JointChain(["l1", "l2"], {"l2": a}), {"a": float("nan")})


def test_fps_reference_is_identical_on_exact_ties() -> None:
    """A lattice is full of exact distance ties: fps and fps_reference agree index for index (float32 distances,
    ties to the first point in fpsample's kd-tree order), from several starts; also on a random cloud."""
    g = np.stack(np.meshgrid(*[np.arange(20)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(np.float32) * 0.01
    for start in (0, 17, 4321, len(g) - 1):
        np.testing.assert_array_equal(fps(g, 2000, start), fps_reference(g, 2000, start))
    plane = np.stack(np.meshgrid(np.arange(90), np.arange(80), indexing="ij"), -1).reshape(-1, 2) * 0.002
    pixels = np.concatenate([plane, np.full((len(plane), 1), 1.5)], 1)  # a flat depth image, back-projected
    np.testing.assert_array_equal(fps(pixels, 1500, 5), fps_reference(pixels, 1500, 5))
    pts = np.random.default_rng(11).random((30000, 3)).astype(np.float32)
    np.testing.assert_array_equal(fps(pts, 3000, 3), fps_reference(pts, 3000, 3))


LOWER_LAYERS = ("pipeline.assets", "pipeline.render", "pipeline.generate", "pipeline.annotate", "pipeline.report",
                "stores", "tasks", "luigi")


def test_geometry_is_the_bottom_layer() -> None:
    """No module of pipeline/geometry imports the asset model, rendering, generation, annotation, reports, the
    stores, the stages or luigi (module level or inside functions)."""
    folder = Path(__file__).resolve().parents[1] / "pipeline" / "geometry"
    files = sorted(folder.glob("*.py"))
    assert len(files) >= 6
    bad = []
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] if node.level == 0 else [f"pipeline.geometry.{node.module or ''}"]
            else:
                continue
            bad += [f"{f.name}: {n}" for n in names if any(n == m or n.startswith(m + ".") for m in LOWER_LAYERS)]
    assert not bad, bad


@pytest.mark.slow
def test_fps_reference_is_identical_at_full_size() -> None:
    """The README's claim at the size it is made for: 100,000 points -> 20,000, index for index (`make test-all`;
    about 20 s of the slow reference)."""
    pts = np.random.default_rng(5).normal(size=(100_000, 3)).astype(np.float32)
    np.testing.assert_array_equal(fps(pts, 20_000, 0), fps_reference(pts, 20_000, 0))


def test_every_category_gets_a_real_camera_distance_range() -> None:
    from pipeline.assets.taxonomy import CATEGORIES
    from pipeline.render.views import REFERENCE_DISTANCE, distance_multiplier_range

    for cat in CATEGORIES:
        lo, hi = distance_multiplier_range(cat)
        ref_lo, ref_hi = REFERENCE_DISTANCE.get(cat, (3.5, 4.1))
        assert lo >= 1.0 and hi / lo == pytest.approx(ref_hi / ref_lo), cat
    assert distance_multiplier_range("Keyboard") == pytest.approx((1.0, 3.5 / 3.0))
    assert distance_multiplier_range("StorageFurniture") == pytest.approx((4.1 / 3.5, 5.2 / 3.5))
