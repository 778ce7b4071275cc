"""Forward kinematics of a URDF joint tree (docs/conventions.md §7) by yourdfpy: link poses and joint frames at a joint state.

The tree is a plain description (`Joint`, `JointChain`, or anything with the same `links` and `joints` attributes,
such as `pipeline.assets.gapartnet_io.ObjectInfo`): this module knows nothing of object folders. Transforms are
(4,4) homogeneous matrices in metres; joint positions are radians (revolute, continuous) or metres (prismatic).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

JOINT_TYPES = ("fixed", "revolute", "prismatic", "continuous")


@dataclass
class Joint:
    """A URDF joint. `origin` (4,4) parent-link -> child-link transform at q = 0 (metres); `axis` (3,) in the
    child frame as written (not necessarily unit); `limit` (lower, upper) in radians or metres."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limit: tuple[float, float]


class KinematicTree(Protocol):
    """What forward kinematics needs: link names and, per child link, the joint that moves it."""

    @property
    def links(self) -> Sequence[str]: ...

    @property
    def joints(self) -> Mapping[str, Joint]: ...


@dataclass
class JointChain:
    """A plain `KinematicTree`: links (any order) and child link -> joint (links without a joint are roots)."""

    links: list[str]
    joints: dict[str, Joint] = field(default_factory=dict)


def _unit(axis: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"joint {name!r}: axis must have shape (3,), got {a.shape}")
    norm = np.linalg.norm(a)
    if not norm > 1e-12:
        raise ValueError(f"joint {name!r} has a zero axis")
    return a / norm


def check_tree(tree: KinematicTree) -> None:
    """Raise ValueError unless every joint names known links, has a (4,4) origin and a known type, and the joints
    form no cycle."""
    links = set(tree.links)
    for child, j in tree.joints.items():
        if j.type not in JOINT_TYPES:
            raise ValueError(f"unsupported joint type {j.type!r} in joint {j.name!r}")
        if child != j.child or j.parent not in links or j.child not in links:
            raise ValueError(f"joint {j.name!r} names an unknown link")
        if np.asarray(j.origin).shape != (4, 4):
            raise ValueError(f"joint {j.name!r}: origin must be (4, 4), got {np.asarray(j.origin).shape}")
    for lk in links:
        seen, cur = {lk}, lk
        while cur in tree.joints:
            cur = tree.joints[cur].parent
            if cur in seen:
                raise ValueError("the joints form a cycle")
            seen.add(cur)


def _urdf(tree: KinematicTree) -> object:
    """The tree as a yourdfpy model with its scene graph (axes normalised; no meshes)."""
    import yourdfpy

    joints = []
    for j in tree.joints.values():
        axis = _unit(j.axis, j.name) if j.type != "fixed" else np.array([1.0, 0.0, 0.0])
        joints.append(yourdfpy.Joint(name=j.name, type=j.type, parent=j.parent, child=j.child,
                                     origin=np.asarray(j.origin, dtype=np.float64), axis=axis))
    robot = yourdfpy.Robot(name="tree", links=[yourdfpy.Link(name=lk) for lk in dict.fromkeys(tree.links)],
                           joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=True, load_meshes=False)


def link_poses(tree: KinematicTree, qpos: Mapping[str, float]) -> dict[str, np.ndarray]:
    """link -> (4,4) link-to-world pose (metres) at joint positions `qpos` (joint name -> radians or metres;
    missing joints at 0). Root links (no joint) sit at the identity. Raises ValueError for a malformed tree.

    pose(child) = pose(parent) @ origin @ motion(q), motion a rotation by q about the unit axis or a translation
    by q along it (yourdfpy's forward kinematics)."""
    check_tree(tree)
    for name, q in qpos.items():
        if not np.isfinite(float(q)):
            raise ValueError(f"joint {name!r}: position {q} is not finite")
    urdf = _urdf(tree)
    robot = urdf.robot  # type: ignore[attr-defined]
    if robot.joints:
        # one value per joint, in the model's joint order (fixed joints ignore theirs)
        urdf.update_cfg([float(qpos.get(j.name, 0.0)) for j in robot.joints])  # type: ignore[attr-defined]
    out: dict[str, np.ndarray] = {}
    for lk in tree.links:
        root = lk
        while root in tree.joints:
            root = tree.joints[root].parent
        T = np.eye(4) if root == lk else urdf.get_transform(frame_to=lk, frame_from=root)  # type: ignore[attr-defined]
        out[lk] = np.array(T, dtype=np.float64)
    return out


def joint_frame(tree: KinematicTree, link: str, poses: Mapping[str, np.ndarray]
                ) -> tuple[str, np.ndarray, np.ndarray, tuple[float, float]]:
    """(type, unit axis (3,) world, origin (3,) world metres, limits) of the joint that moves `link`, given the
    (4,4) world poses of the links (`link_poses`). A fixed joint gives a zero axis and limits (0, 0)."""
    j = tree.joints[link]
    T = np.asarray(poses[j.parent], dtype=np.float64) @ j.origin
    if T.shape != (4, 4):
        raise ValueError(f"pose of {j.parent!r} must be (4, 4)")
    if j.type == "fixed":
        return "fixed", np.zeros(3), T[:3, 3].copy(), (0.0, 0.0)
    axis = T[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
    return j.type, axis, T[:3, 3].copy(), j.limit


__all__ = ["JOINT_TYPES", "Joint", "JointChain", "KinematicTree", "check_tree", "joint_frame", "link_poses"]
