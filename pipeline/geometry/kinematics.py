"""Forward kinematics of a parsed GAPartNet URDF (GAPART.md §4): link poses and joint frames at a joint state."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.assets.gapartnet_io import ObjectInfo


def joint_motion(joint_type: str, axis: np.ndarray, q: float) -> np.ndarray:
    """(4,4) motion of a child link in its joint frame: rotation q (rad) about `axis` or translation q (m) along it."""
    T = np.eye(4)
    if joint_type in ("revolute", "continuous"):
        T[:3, :3] = Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * q).as_matrix()
    elif joint_type == "prismatic":
        T[:3, 3] = np.asarray(axis, float) / np.linalg.norm(axis) * q
    return T


def link_poses(info: ObjectInfo, qpos: Mapping[str, float]) -> dict[str, np.ndarray]:
    """link -> (4,4) world pose for joint positions `qpos` (joint name -> value; missing joints at 0)."""
    out: dict[str, np.ndarray] = {}

    def pose(name: str) -> np.ndarray:
        if name in out:
            return out[name]
        j = info.joints.get(name)
        if j is None:
            T = np.eye(4)
        else:
            T = pose(j.parent) @ j.origin @ joint_motion(j.type, j.axis, float(qpos.get(j.name, 0.0)))
        out[name] = T
        return T

    for lk in info.links:
        pose(lk)
    return out


def joint_frame(info: ObjectInfo, link: str, poses: Mapping[str, np.ndarray]) -> tuple[str, np.ndarray, np.ndarray,
                                                                                      tuple[float, float]]:
    """(type, unit axis (3,) world, origin (3,) world, limits) of the joint that moves `link`, at `poses`."""
    j = info.joints[link]
    T = poses[j.parent] @ j.origin
    if j.type == "fixed":
        return "fixed", np.zeros(3), T[:3, 3].copy(), (0.0, 0.0)
    axis = T[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
    return j.type, axis, T[:3, 3].copy(), j.limit
