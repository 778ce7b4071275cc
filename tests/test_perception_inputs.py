"""The input contract and the augmentations: NPCS targets, poses and sizes stay consistent with the transformed
points under rotation, scale and mirror, the pose stays a rotation, and a mirrored door keeps its conventions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.perception.inputs import MIRROR, MIRROR_FLIP, augment_view, network_input, sample_augmentation


def _scene(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Nine parts, one of each class, with points on them: p = R (npcs ‖S‖) + t."""
    R = Rotation.random(9, random_state=1).as_matrix()
    t = rng.uniform(-0.5, 0.5, (9, 3))
    S = rng.uniform(0.05, 0.3, (9, 3))
    npcs = rng.uniform(-0.5, 0.5, (900, 3)) * (S / np.linalg.norm(S, axis=1, keepdims=True)).repeat(100, 0)
    inst = np.arange(900) // 100
    xyz = np.einsum("kij,kj->ki", R[inst], npcs * np.linalg.norm(S, axis=1)[inst, None]) + t[inst]
    return {"xyz": xyz, "rgb": rng.uniform(0, 1, (900, 3)), "npcs": npcs, "sem": inst + 1, "inst_R": R,
            "inst_t": t, "inst_size": S, "inst_class": np.arange(1, 10), "inst": inst}


def test_network_input_is_the_unit_ball_and_rgb_over_255() -> None:
    xyz, rgb = network_input(np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]]), np.array([[255, 0, 51]] * 2, np.uint8),
                             np.array([2.0, 2.0, 2.0]), 2.0)
    np.testing.assert_allclose(xyz, [[-0.5, 0, 0.5], [0.5, 0, -0.5]])
    np.testing.assert_allclose(rgb[0], [1.0, 0.0, 0.2])
    assert xyz.dtype == rgb.dtype == np.float32
    with pytest.raises(ValueError):
        network_input(xyz, rgb, np.zeros(3), 0.0)


@pytest.mark.parametrize("mirror", [False, True])
def test_targets_follow_the_geometry(mirror: bool) -> None:
    rng = np.random.default_rng(0)
    s = _scene(rng)
    aug = sample_augmentation(rng, mirror_probability=1.0 if mirror else 0.0, position_sigma=0.0)
    assert aug.mirror == mirror
    out = augment_view(aug, rng, s["xyz"], s["rgb"], s["npcs"], s["sem"], s["inst_R"], s["inst_t"], s["inst_size"],
                       s["inst_class"])
    np.testing.assert_allclose(np.linalg.det(out["inst_R"]), 1.0, atol=1e-9)  # still rotations
    inst = s["inst"]
    norms = np.linalg.norm(out["inst_size"], axis=1)
    rebuilt = np.einsum("kij,kj->ki", out["inst_R"][inst], out["npcs"].astype(np.float64) * norms[inst, None]) \
        + out["inst_t"][inst]
    np.testing.assert_allclose(rebuilt, out["xyz"], atol=1e-5)  # npcs', R', t', S' describe the new points
    assert np.abs(out["npcs"]).max() <= 0.5 + 1e-6
    if not mirror:
        np.testing.assert_allclose(out["npcs"], s["npcs"], atol=1e-7), "a similarity leaves NPCS unchanged"


def test_a_mirrored_door_keeps_its_conventions() -> None:
    """Door (class 4): x = hinge axis with opening the positive rotation, y from the hinge towards the free edge,
    z the front normal. Mirrored, the hinge edge and the free edge are the mirror images of the old ones, the front
    faces the mirrored front, and opening (a positive rotation about the new x) moves the free edge as the mirror
    image of the old opening does."""
    rng = np.random.default_rng(3)
    R, t, S = Rotation.random(random_state=4).as_matrix(), rng.uniform(-0.3, 0.3, 3), np.array([0.02, 0.4, 0.6])
    aug = sample_augmentation(rng, mirror_probability=1.0)
    out = augment_view(aug, rng, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.array([0]), R[None],
                       t[None], S[None], np.array([4]))
    A, R2, t2, S2 = aug.linear, out["inst_R"][0], out["inst_t"][0], out["inst_size"][0]
    hinge = t + R @ [0, -S[1] / 2, 0]
    free = t + R @ [0, S[1] / 2, 0]
    np.testing.assert_allclose(t2 + R2 @ [0, -S2[1] / 2, 0], A @ hinge, atol=1e-12)
    np.testing.assert_allclose(t2 + R2 @ [0, S2[1] / 2, 0], A @ free, atol=1e-12)
    np.testing.assert_allclose(R2[:, 2], A @ R[:, 2] / aug.scale, atol=1e-12)  # front normal
    # opening by a small angle about the hinge: mirror image of the old opening
    theta = 0.3
    old = hinge + Rotation.from_rotvec(theta * R[:, 0]).as_matrix() @ (free - hinge)
    new = A @ hinge + Rotation.from_rotvec(theta * R2[:, 0]).as_matrix() @ (A @ free - A @ hinge)
    np.testing.assert_allclose(new, A @ old, atol=1e-12)
    assert MIRROR_FLIP[4] @ MIRROR_FLIP[4] == pytest.approx(np.eye(3)) and np.linalg.det(MIRROR) == -1
