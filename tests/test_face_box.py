"""The face fit (`pipeline.geometry.face_box`): a door box that the NPCS fit turned and moved is put back on the
face its points show; points that are no face leave it alone; `fit_pose` applies it to the classes named."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.evaluation.inference import InferenceConfig, fit_pose
from pipeline.evaluation.pose_errors import rotation_angle
from pipeline.geometry.face_box import fit_face

SIZE = np.array([0.40, 0.30, 0.02])  # a door: hinge axis x, hinge -> free edge y, front normal z
R_TRUE = Rotation.from_euler("xyz", [170.0, 25.0, 10.0], degrees=True).as_matrix()
T_TRUE = np.array([0.1, -0.05, 1.2])


def _front_points(rng: np.random.Generator, n: int = 1500, visible: float = 1.0) -> np.ndarray:
    """(n,3) points of the box's +z face (the `visible` share of it along x), 1 mm of noise, in the frame whose
    origin is the camera; the face looks towards it."""
    local = np.stack([rng.uniform(-0.5, -0.5 + visible, n) * SIZE[0], rng.uniform(-0.5, 0.5, n) * SIZE[1],
                      np.full(n, SIZE[2] / 2)], axis=1)
    pts = local @ R_TRUE.T + T_TRUE + rng.normal(0, 0.001, (n, 3))
    assert ((-T_TRUE) @ R_TRUE[:, 2]) > 0  # the camera sees the front
    return pts


def _wrong(turn_deg: float, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Q = Rotation.from_rotvec(np.radians(turn_deg) * np.array([0.6, 0.0, 0.8])).as_matrix()
    return Q @ R_TRUE, T_TRUE + shift


def test_a_turned_and_moved_door_box_goes_back_onto_its_face() -> None:
    """20° off about an axis with an in-face and a normal part, 8 cm off: the fit lands within 2° and 5 mm, and
    the size in the face is the face's. Catches: no turn onto the normal, no spin about it, the centre not moved."""
    rng = np.random.default_rng(0)
    R0, t0 = _wrong(20.0, np.array([0.08, 0.0, -0.03]))
    fit = fit_face(_front_points(rng), R0, t0, SIZE * 1.3, np.zeros(3))
    assert fit.applied and fit.normal_axis == 2
    assert rotation_angle(fit.R, R_TRUE) < 2.0
    assert np.linalg.norm(fit.t - T_TRUE) < 0.005
    np.testing.assert_allclose(fit.size[:2], SIZE[:2], atol=0.01)
    assert fit.size[2] == pytest.approx(SIZE[2] * 1.3)  # the depth behind the face is the estimate's


def test_the_face_keeps_the_boxs_own_axis_signs() -> None:
    """An estimate whose normal axis points away from the camera keeps pointing away (the joint recipes read the
    axes' signs; the fit turns by the least rotation), and its in-face error (20° about the normal) is undone in
    the right sense. Catches: the normal taken towards the viewpoint always; the spin turned about the normal
    towards the viewpoint instead of the box's own axis (which doubles the error of such a box)."""
    rng = np.random.default_rng(1)
    flip = np.diag([-1.0, 1.0, -1.0])  # turned 180° about y: z now points into the object
    spun = Rotation.from_rotvec(np.radians(20.0) * R_TRUE[:, 2]).as_matrix()
    fit = fit_face(_front_points(rng), spun @ R_TRUE @ flip, T_TRUE, SIZE, np.zeros(3))
    assert rotation_angle(fit.R, R_TRUE @ flip) < 2.0
    assert fit.R[:, 2] @ R_TRUE[:, 2] < -0.99


def test_a_box_whose_normal_is_its_y_axis_is_spun_back_too() -> None:
    """The same door with its box axes relabelled (the thin axis as y, a proper rotation) and 20° off in the face:
    the fit undoes the 20°. Catches: the spin's sense tied to the normal axis being z."""
    rng = np.random.default_rng(7)
    relabel = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # columns: x, -z, y
    R_lab = R_TRUE @ relabel
    spun = Rotation.from_rotvec(np.radians(20.0) * R_TRUE[:, 2]).as_matrix()
    fit = fit_face(_front_points(rng), spun @ R_lab, T_TRUE, SIZE[[0, 2, 1]], np.zeros(3))
    assert fit.normal_axis == 1
    assert rotation_angle(fit.R, R_lab) < 2.0


def test_points_that_are_no_face_leave_the_box_as_it_was() -> None:
    """A cube's surface points are not planar: nothing changes, `applied` is False. Catches: a fit forced on
    any cloud."""
    rng = np.random.default_rng(2)
    cube = rng.uniform(-0.1, 0.1, (800, 3))
    cube[np.arange(800), rng.integers(0, 3, 800)] = rng.choice([-0.1, 0.1], 800)
    R0, t0 = _wrong(20.0, np.array([0.08, 0.0, 0.0]))
    fit = fit_face(cube + T_TRUE, R0, t0, SIZE, np.zeros(3))
    assert not fit.applied
    np.testing.assert_array_equal(fit.R, R0)
    np.testing.assert_array_equal(fit.t, t0)


def test_contain_moves_an_occluded_faces_box_only_as_far_as_its_points_need() -> None:
    """Half the face seen (along x): "rectangle" shrinks the box to the seen half; "contain" keeps the estimated
    size and moves the box just enough to hold the points, so a box that already holds them keeps its centre in
    the face. Catches: contain centring on the points, or not moving a box that leaves points out."""
    rng = np.random.default_rng(3)
    pts = _front_points(rng, visible=0.5)
    rect = fit_face(pts, R_TRUE, T_TRUE, SIZE, np.zeros(3))
    assert rect.size[0] == pytest.approx(SIZE[0] / 2, abs=0.01)
    held = fit_face(pts, R_TRUE, T_TRUE, SIZE, np.zeros(3), in_face="contain")
    assert held.size[0] == pytest.approx(SIZE[0])
    assert np.linalg.norm(held.t - T_TRUE) < 0.003
    off = fit_face(pts, R_TRUE, T_TRUE + 0.15 * R_TRUE[:, 0], SIZE, np.zeros(3), in_face="contain")
    lo = (pts @ R_TRUE[:, 0]).min()
    assert (off.t @ R_TRUE[:, 0]) - SIZE[0] / 2 == pytest.approx(lo, abs=0.006)  # moved back to the points' edge
    with pytest.raises(ValueError, match="in_face"):
        fit_face(pts, R_TRUE, T_TRUE, SIZE, np.zeros(3), in_face="centre")


def test_fit_pose_corrects_the_classes_it_is_told_to() -> None:
    """A door instance (class 4) whose predicted NPCS are turned by 20°: the plain fit follows the NPCS, the fit
    with the door among `face_classes` lands on the face. Catches: `face_classes` not read."""
    rng = np.random.default_rng(4)
    pts = _front_points(rng)
    Q = Rotation.from_rotvec(np.radians(20.0) * np.array([0.6, 0.0, 0.8])).as_matrix()
    diag = float(np.linalg.norm(SIZE))
    npcs = ((pts - T_TRUE) @ (Q @ R_TRUE)) / diag  # what a network turned by Q predicts
    center, radius = pts.mean(0), 0.5
    xyz = (pts - center) / radius
    plain = fit_pose(npcs, xyz, 4, center, radius, InferenceConfig(ransac_iterations=20), seed=0)
    faced = fit_pose(npcs, xyz, 4, center, radius, InferenceConfig(ransac_iterations=20, face_classes=(4,)), seed=0)
    assert rotation_angle(plain.R, R_TRUE) > 15.0
    assert rotation_angle(faced.R, R_TRUE) < 2.0
    assert np.linalg.norm(faced.t - T_TRUE) < 0.005


def test_a_profiles_face_classes_are_names_checked_before_any_work() -> None:
    """`perception_args` turns the profile's names into ids and refuses an unknown one, naming the classes."""
    from pipeline.evaluation.inference import perception_args
    from schemas.profile import PROFILES, Profile

    def names(classes: list[str]) -> Profile:
        return PROFILES["smoke"].model_copy(update={"pose_face_classes": classes})

    args = perception_args("p", {}, names(["hinge_door", "slider_drawer"]))
    assert args["face_classes"] == [4, 5]
    with pytest.raises(ValueError, match="unknown part class 'door'.*hinge_door"):
        perception_args("p", {}, names(["door"]))
