"""A hand-built cabinet with one door, opened to a known angle, seen by a known camera: boxes, labels and joint
parameters equal values computed by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.annotate.view_labels import annotate_view
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.model import ArticulatedObject, Link, Prim
from pipeline.assets.urdf import URDF_NAME, write_folder
from pipeline.geometry.boxes import frame_xy, points_in_box
from pipeline.geometry.camera import intrinsics, look_at
from pipeline.geometry.sampling import sample_view
from pipeline.render.scene import get_camera, load_articulation, remove_articulation
from pipeline.render.views import capture, check_view
from pipeline.skip import SkipObject

X, Y, Z = np.eye(3)
NORM_S = float(np.sqrt(0.6**2 + 0.5**2 + 0.02**2))
TOL = 1e-5
"""metres: the URDF writes rpy 1.5708 (not exactly pi/2) and 6-decimal meshes, as GAPartNet does"""


def _cabinet(tmp_path: Path) -> Path:
    obj = ArticulatedObject("hand", "StorageFurniture", materials={"m": ((0.6, 0.5, 0.4), 0.0, 0.5)})
    obj.links.append(Link("link_0", [Prim("box", np.zeros(3), np.eye(3), np.array([0.4, 0.5, 0.6]), "m")]))
    # door: 2 cm thick, 50 cm wide (y), 60 cm tall (z), 2 mm in front of the body's front face x = -0.2
    R = np.stack([Z, Y, -X], axis=1)  # x = hinge axis (up), y = hinge -> free edge (+y), z = front normal (-x)
    centre = np.array([-0.212, 0.0, 0.0])
    obj.links.append(Link("link_1", [Prim("box", centre, R, np.array([0.6, 0.5, 0.02]), "m")], parent="link_0",
                          joint_type="revolute", joint_origin=np.array([-0.212, -0.25, 0.0]), joint_axis=Z,
                          limit=(0.0, 1.6), gapart="hinge_door", part_R=R))
    return write_folder(obj, tmp_path / "hand")


# By hand: the door turned by +90° about +z through the hinge (-0.212, -0.25, 0): its centre moves from
# (0, +0.25, 0) relative to the hinge to (-0.25, 0, 0), i.e. to (-0.462, -0.25, 0); its axes become x = +z,
# y = -x, z = -y. The camera at (-2, 0, 0) looks along +x with z up: camera x = -world y, camera y = -world z,
# camera z = world x + 2.
HAND_CENTRE_CAM = np.array([0.25, 0.0, 1.538])
HAND_R_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: part x, y, z in camera axes
HAND_CORNER0_CAM = np.array([0.26, 0.3, 1.288])  # (-x, +y, +z) corner: centre - 0.3 x + 0.25 y + 0.01 z (world)
HAND_AXIS_CAM = np.array([0.0, -1.0, 0.0])
HAND_ORIGIN_CAM = np.array([0.25, 0.0, 1.788])
CAM = look_at(np.array([-2.0, 0.0, 0.0]), np.zeros(3))


def test_labels_boxes_and_joint_equal_hand_values(tmp_path: Path) -> None:
    info = read_object(_cabinet(tmp_path))
    door_pts_world = np.array([[-0.462, -0.25, 0.0], [-0.462 - 0.2, -0.25 - 0.01, 0.25]])
    body_pt = np.array([[-0.2, 0.1, 0.1]])
    world = np.concatenate([door_pts_world, body_pt])
    xyz = (world - CAM[:3, 3]) @ CAM[:3, :3]
    lab = annotate_view(info, {"joint_1": np.pi / 2}, CAM, xyz, np.array([2, 2, 1]), ["base", "link_0", "link_1"])
    assert list(lab.sem) == [4, 4, 0] and list(lab.ins) == [0, 0, -100]
    np.testing.assert_allclose(lab.inst_t[0], HAND_CENTRE_CAM, atol=TOL)
    np.testing.assert_allclose(lab.inst_R[0], HAND_R_CAM, atol=TOL)
    np.testing.assert_allclose(lab.inst_size[0], [0.6, 0.5, 0.02], atol=TOL)
    np.testing.assert_allclose(lab.inst_bbox[0][0], HAND_CORNER0_CAM, atol=TOL)
    assert lab.inst_joint_type == ["revolute"]
    np.testing.assert_allclose(lab.inst_joint_axis[0], HAND_AXIS_CAM, atol=TOL)
    np.testing.assert_allclose(lab.inst_joint_origin[0], HAND_ORIGIN_CAM, atol=TOL)
    np.testing.assert_allclose(lab.inst_joint_range[0], [0.0, 1.6])
    assert lab.inst_qpos[0] == pytest.approx(np.pi / 2)
    # NPCS: the centre maps to 0; the second point's world offset from the centre (-0.2, -0.01, 0.25) is
    # 0.25 x + 0.2 y + 0.01 z in the turned part axes (x = +z, y = -x, z = -y)
    np.testing.assert_allclose(lab.npcs[0], 0.0, atol=TOL)
    np.testing.assert_allclose(lab.npcs[1], np.array([0.25, 0.2, 0.01]) / NORM_S, atol=TOL)


def _cabinet_with_sliders(tmp_path: Path) -> Path:
    """The 0.4 x 0.5 x 0.6 m body with a drawer sliding out along -x and a button on top pressed along -z."""
    obj = ArticulatedObject("sliders", "StorageFurniture", materials={"m": ((0.6, 0.5, 0.4), 0.0, 0.5)})
    obj.links.append(Link("link_0", [Prim("box", np.zeros(3), np.eye(3), np.array([0.4, 0.5, 0.6]), "m")]))
    drawer_R = frame_xy(-X, -Y)  # x = pull-out (-x world), y = -y world, z = up
    obj.links.append(Link("link_1", [Prim("box", np.array([-0.1, 0.0, -0.2]), np.eye(3), np.array([0.2, 0.4, 0.15]),
                                          "m")], parent="link_0", joint_type="prismatic",
                          joint_origin=np.array([-0.2, 0.0, -0.2]), joint_axis=-X, limit=(0.0, 0.3),
                          gapart="slider_drawer", part_R=drawer_R))
    obj.links.append(Link("link_2", [Prim("box", np.array([0.0, 0.1, 0.315]), np.eye(3), np.array([0.04, 0.04, 0.02]),
                                          "m")], parent="link_0", joint_type="prismatic",
                          joint_origin=np.array([0.0, 0.1, 0.315]), joint_axis=-Z, limit=(0.0, 0.008),
                          gapart="slider_button", part_R=np.eye(3)))
    return write_folder(obj, tmp_path / "sliders")


# By hand, same camera as the door (camera x = -world y, camera y = -world z, camera z = world x + 2):
# the drawer pulled out 0.25 m along -x: centre (-0.1, 0, -0.2) -> (-0.35, 0, -0.2), camera (0, 0.2, 1.65); its
# axes x = -x, y = -y, z = +z world are camera (0,0,-1), (1,0,0), (0,-1,0). Its joint: axis -x world = camera
# (0, 0, -1), origin at the joint on the body side (-0.2, 0, -0.2) = camera (0, 0.2, 1.8), whatever the opening.
# The button pressed 6 mm along -z: centre (0, 0.1, 0.315) -> (0, 0.1, 0.309), camera (-0.1, -0.309, 2); axis -z
# world = camera (0, 1, 0); origin (0, 0.1, 0.315) = camera (-0.1, -0.315, 2).
DRAWER_CENTRE_CAM = np.array([0.0, 0.2, 1.65])
DRAWER_R_CAM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
DRAWER_AXIS_CAM = np.array([0.0, 0.0, -1.0])
DRAWER_ORIGIN_CAM = np.array([0.0, 0.2, 1.8])
BUTTON_CENTRE_CAM = np.array([-0.1, -0.309, 2.0])
BUTTON_R_CAM = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
BUTTON_AXIS_CAM = np.array([0.0, 1.0, 0.0])
BUTTON_ORIGIN_CAM = np.array([-0.1, -0.315, 2.0])


def test_prismatic_drawer_and_button_equal_hand_values(tmp_path: Path) -> None:
    info = read_object(_cabinet_with_sliders(tmp_path))
    q = {"joint_1": 0.25, "joint_2": 0.006}
    drawer_pt = np.array([-0.35 + 0.05, 0.1, -0.2 + 0.02])  # centre + (0.05, 0.1, 0.02) world
    world = np.array([drawer_pt, [0.0, 0.1, 0.309], [0.1, 0.0, 0.0]])
    xyz = (world - CAM[:3, 3]) @ CAM[:3, :3]
    lab = annotate_view(info, q, CAM, xyz, np.array([2, 3, 1]), ["base", "link_0", "link_1", "link_2"])
    assert list(lab.sem) == [5, 3, 0] and list(lab.ins) == [0, 1, -100]
    assert lab.inst_link == ["link_1", "link_2"] and lab.inst_joint_type == ["prismatic", "prismatic"]
    np.testing.assert_allclose(lab.inst_t, [DRAWER_CENTRE_CAM, BUTTON_CENTRE_CAM], atol=TOL)
    np.testing.assert_allclose(lab.inst_R, [DRAWER_R_CAM, BUTTON_R_CAM], atol=TOL)
    np.testing.assert_allclose(lab.inst_size, [[0.2, 0.4, 0.15], [0.04, 0.04, 0.02]], atol=TOL)
    np.testing.assert_allclose(lab.inst_joint_axis, [DRAWER_AXIS_CAM, BUTTON_AXIS_CAM], atol=TOL)
    np.testing.assert_allclose(lab.inst_joint_origin, [DRAWER_ORIGIN_CAM, BUTTON_ORIGIN_CAM], atol=TOL)
    np.testing.assert_allclose(lab.inst_joint_range, [[0.0, 0.3], [0.0, 0.008]], atol=1e-9)
    np.testing.assert_allclose(lab.inst_qpos, [0.25, 0.006])
    # the drawer point's world offset (0.05, 0.1, 0.02) is (-0.05, -0.1, 0.02) in the drawer axes; the button point
    # is the button's centre
    np.testing.assert_allclose(lab.npcs[0], np.array([-0.05, -0.1, 0.02]) / np.linalg.norm([0.2, 0.4, 0.15]),
                               atol=TOL)
    np.testing.assert_allclose(lab.npcs[1], 0.0, atol=TOL)
    # at rest the boxes are where they were built, and the joint origins do not move
    rest = annotate_view(info, {}, CAM, xyz, np.array([2, 3, 1]), ["base", "link_0", "link_1", "link_2"])
    np.testing.assert_allclose(rest.inst_t, [DRAWER_CENTRE_CAM + [0, 0, 0.25], BUTTON_CENTRE_CAM + [0, -0.006, 0]],
                               atol=TOL)
    np.testing.assert_allclose(rest.inst_joint_origin, lab.inst_joint_origin, atol=1e-12)


def test_rendered_hand_built_view(tmp_path: Path) -> None:
    """The same door and camera through SAPIEN: every sampled door point is labelled 4 and lies in the hand box."""
    folder = _cabinet(tmp_path)
    info = read_object(folder)
    art = load_articulation(str(folder / URDF_NAME))
    try:
        art.set_qpos(np.array([np.pi / 2], dtype=np.float32))
        ids = {lk.entity.per_scene_id: info.links.index(lk.name) for lk in art.links}
        cap = capture(get_camera(200, 200, 35.0), CAM, ids)
    finally:
        remove_articulation(art)
    assert check_view(cap.depth, cap.link_seg) is None
    s = sample_view(cap.depth, intrinsics(200, 200, 35.0), cap.rgb, cap.link_seg, 300)
    lab = annotate_view(info, {"joint_1": float(np.float32(np.pi / 2))}, CAM, s["xyz"].astype(np.float64),
                        s["link"], info.links)
    door = s["link"] == info.links.index("link_1")
    assert door.sum() > 20 and (lab.sem[door] == 4).all() and (lab.sem[~door] == 0).all()
    assert points_in_box(s["xyz"][door], HAND_R_CAM, HAND_CENTRE_CAM, np.array([0.6, 0.5, 0.02]), 1e-3).all()


def test_check_view_reasons() -> None:
    depth = np.ones((20, 20), np.float32)
    seg = np.full((20, 20), -1, np.int16)
    seg[5:10, 5:10] = 1
    depth[seg < 0] = 0
    assert check_view(depth, seg) is None
    bad = depth.copy()
    bad[6, 6] = np.nan
    assert "NaN" in str(check_view(bad, seg))
    assert "out of frame" in str(check_view(np.zeros_like(depth), np.full_like(seg, -1)))
    cut = seg.copy()
    cut[0, 5] = 1
    assert "cut off" in str(check_view(depth, cut))


def test_view_with_object_out_of_frame_is_refused(tmp_path: Path) -> None:
    """A real SAPIEN picture with the camera turned away from the object."""
    folder = _cabinet(tmp_path)
    info = read_object(folder)
    art = load_articulation(str(folder / URDF_NAME))
    try:
        ids = {lk.entity.per_scene_id: info.links.index(lk.name) for lk in art.links}
        away = look_at(np.array([-2.0, 0.0, 0.0]), np.array([-4.0, 0.0, 0.0]))
        cap = capture(get_camera(64, 64, 35.0), away, ids)
    finally:
        remove_articulation(art)
    assert "out of frame" in str(check_view(cap.depth, cap.link_seg))


def test_too_few_foreground_pixels_is_skipped() -> None:
    depth = np.zeros((10, 10), np.float32)
    seg = np.full((10, 10), -1, np.int16)
    depth[2:4, 2:4], seg[2:4, 2:4] = 1.0, 0
    with pytest.raises(SkipObject, match="only 4 foreground pixels, fewer than the 5 points"):
        sample_view(depth, intrinsics(10, 10, 35), np.zeros((10, 10, 3), np.uint8), seg, 5)
