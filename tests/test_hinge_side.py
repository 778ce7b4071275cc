"""The hinge edge of a door read off its handle (`pipeline.geometry.hinge_side`, `inference.resolve_hinges`)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.assets.generate import generate_object
from pipeline.assets.recipes import joint_from_box
from pipeline.assets.taxonomy import PART_NAMES
from pipeline.evaluation.inference import InferenceConfig, PartPose, instance_centres, resolve_hinges
from pipeline.evaluation.pose_errors import rotation_angle
from pipeline.geometry.hinge_side import _TURNS, FLIP, MIN_OFFSET, hinge_from_handle

DOOR, LID, LINE = PART_NAMES.index("hinge_door"), PART_NAMES.index("hinge_lid"), PART_NAMES.index("line_fixed_handle")


def _tight_box(vertices: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t (3,), size (3,)) of the box with axes R (3,3) tight around vertices (N,3)."""
    local = vertices @ R
    lo, hi = local.min(0), local.max(0)
    return R @ ((lo + hi) / 2), hi - lo


def _doors_with_handles(category: str, seeds: range) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(R, t, size, every fixed handle's centre (H,3)) of every hinge door of generated `category` objects that
    carries a fixed handle, the annotation's canonical frame; the handles are all the object's (a double door's
    other handle, the drawers' handles), as a view shows them."""
    out = []
    for seed in seeds:
        obj = generate_object(category, f"{category}-{seed}", seed)
        fixed = [h for h in obj.links if h.gapart in ("line_fixed_handle", "round_fixed_handle")]
        centres = np.array([h.vertices().mean(0) for h in fixed]).reshape(-1, 3)
        for lk in obj.links:
            if lk.gapart == "hinge_door" and lk.part_R is not None and any(h.parent == lk.name for h in fixed):
                t, size = _tight_box(lk.vertices(), lk.part_R)
                out.append((lk.part_R, t, size, centres))
    return out


@pytest.mark.parametrize("category", ["StorageFurniture", "Microwave", "Oven", "Refrigerator", "Safe", "Door"])
def test_the_generators_doors_get_their_hinge_back_from_their_handle(category: str) -> None:
    doors = _doors_with_handles(category, range(6))
    assert doors, f"no {category} door with a handle in 6 seeds"
    for R, t, size, handles in doors:
        assert hinge_from_handle(R, t, size, handles).quarter_turns == 0  # the annotation already agrees
        for k in (1, 2, 3):  # a box turned about its normal: the hinge on another edge
            wrong_R, wrong_size = R @ _TURNS[k], size[[1, 0, 2]] if k % 2 else size
            side = hinge_from_handle(wrong_R, t, wrong_size, handles)
            assert side.quarter_turns == 4 - k and side.handles == 1  # its own handle alone
            assert rotation_angle(side.R, R) < 1e-6
            np.testing.assert_allclose(side.size, size, atol=1e-12)
        for k in range(4):  # the door's other frame (z into the object, x reversed), turned: back to the annotated
            wrong_R, wrong_size = R @ FLIP @ _TURNS[k], size[[1, 0, 2]] if k % 2 else size
            side = hinge_from_handle(wrong_R, t, wrong_size, handles)
            assert side.flipped and side.quarter_turns == k and side.handles == 1  # FLIP·T_k·FLIP = T_-k
            assert rotation_angle(side.R, R) < 1e-6


def _panel() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # a door 0.8 (x, the hinge) by 0.5 (y) by 0.02 facing +z, its centre at (0, 0, 1)
    return np.eye(3), np.array([0.0, 0.0, 1.0]), np.array([0.8, 0.5, 0.02])


def test_a_handle_near_the_middle_or_off_the_panel_leaves_the_box() -> None:
    R, t, size = _panel()
    near_middle = t + np.array([0.0, -0.8 * MIN_OFFSET * 0.25, 0.03])  # below MIN_OFFSET along every axis
    assert hinge_from_handle(R, t, size, [near_middle]).quarter_turns == 0
    beside = t + np.array([0.0, -0.5, 0.03])  # past the panel's edge and its margin
    in_front = t + np.array([0.0, -0.2, 0.4])  # over the panel but far in front of it
    far_behind = t + np.array([0.0, -0.2, -0.4])
    for h in (beside, in_front, far_behind):
        side = hinge_from_handle(R, t, size, [h])
        assert side.quarter_turns == 0 and side.handles == 0
        np.testing.assert_array_equal(side.R, R)
    on = t + np.array([0.0, -0.2, 0.03])  # 0.8 of the half extent towards -y: the hinge is at +y
    side = hinge_from_handle(R, t, size, [on])
    assert side.quarter_turns == 2 and side.handles == 1
    np.testing.assert_allclose(side.R[:, 2], R[:, 2], atol=1e-12)  # the normal stays
    np.testing.assert_allclose(side.R[:, 1], [0.0, -1.0, 0.0], atol=1e-12)
    assert not side.flipped
    behind = t + np.array([0.0, -0.2, -0.03])  # the box's z points away from the handle: its other frame first
    side = hinge_from_handle(R, t, size, [behind])
    assert side.flipped and side.quarter_turns == 2
    np.testing.assert_allclose(side.R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)  # y and z towards the handle


def _pose(cls: int, R: np.ndarray, t: np.ndarray, size: np.ndarray) -> PartPose:
    jtype, axis, origin = joint_from_box(cls, R, t, size)
    return PartPose(R, t, size, 1.0, np.ones(5, bool), jtype, axis, origin)


def test_resolve_hinges_turns_the_named_classes_and_recomputes_their_joint() -> None:
    """The handle counts by its points' centre, even when its own pose fit failed (a few dozen points)."""
    R, t, size = _panel()
    failed = PartPose(np.full((3, 3), np.nan), np.full(3, np.nan), np.full(3, np.nan), float("nan"),
                      np.zeros(5, bool), "", None, None, ok=False)
    door, lid = _pose(DOOR, R, t, size), _pose(LID, R, t, size)
    handle_centre = t + np.array([0.0, -0.2, 0.03])
    points = np.concatenate([t + np.array([[0.1, 0.1, 0.01], [-0.1, 0.0, 0.01]]), handle_centre + [[0.01, 0, 0],
                                                                                                  [-0.01, 0, 0]]])
    masks = np.array([[1, 1, 0, 0], [0, 0, 1, 1], [1, 1, 0, 0], [1, 1, 0, 0]], bool)
    centres = instance_centres(masks, points)
    np.testing.assert_allclose(centres[1], handle_centre, atol=1e-12)
    classes = np.array([DOOR, LINE, LID, DOOR])
    out = resolve_hinges([door, failed, lid, failed], classes, centres, InferenceConfig(hinge_classes=(DOOR,)))
    assert out[1] is failed and out[2] is lid and out[3] is failed  # a handle, not a named class, a failed fit
    assert out[0] is not door
    np.testing.assert_allclose(out[0].R[:, 1], [0.0, -1.0, 0.0], atol=1e-12)
    assert out[0].joint_origin is not None and out[0].joint_axis is not None
    np.testing.assert_allclose(out[0].joint_origin[1], 0.25, atol=1e-12)  # the hinge: the edge away from the handle
    assert door.joint_origin is not None and door.joint_origin[1] == pytest.approx(-0.25)  # the NPCS fit's edge
    np.testing.assert_allclose(np.abs(out[0].joint_axis), [1.0, 0.0, 0.0], atol=1e-12)
    # without the classes (the seed's fit) nothing moves; without a handle neither
    assert resolve_hinges([door, failed], classes[:2], centres[:2], InferenceConfig())[0] is door
    assert resolve_hinges([door], classes[:1], centres[:1], InferenceConfig(hinge_classes=(DOOR,)))[0] is door


def test_a_profiles_hinge_classes_reach_the_inference_settings_checked() -> None:
    """`perception_args` passes `pose_hinge_classes` on as ids (what Evaluate and the episodes build their
    `InferenceConfig` from) and refuses an unknown name, naming the field."""
    from pipeline.evaluation.inference import perception_args
    from schemas.profile import PROFILES

    smoke = PROFILES["smoke"]
    assert perception_args("p", {}, smoke)["hinge_classes"] == [DOOR]
    with pytest.raises(ValueError, match="pose_hinge_classes: unknown part class 'door'"):
        perception_args("p", {}, smoke.model_copy(update={"pose_hinge_classes": ["door"]}))
