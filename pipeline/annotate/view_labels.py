"""Per-view annotation (docs/conventions.md §7, §8): posed part boxes, per-point semantic / instance / NPCS, joints — all in
the view's OpenCV camera frame, metres."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.assets.gapartnet_io import ObjectInfo
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.geometry.boxes import box_pose, transform_box
from pipeline.geometry.kinematics import joint_frame, link_poses
from pipeline.geometry.npcs import npcs

NO_INSTANCE = -100


@dataclass
class ViewLabels:
    """sem (N,) int8, ins (N,) int32 (-100 none), npcs (N,3) float32; per visible instance I: link names, class ids,
    bbox (I,8,3), R (I,3,3), t (I,3), size (I,3), joint type, axis (I,3), origin (I,3), range (I,2), qpos (I,),
    number of points (I,)."""

    sem: np.ndarray
    ins: np.ndarray
    npcs: np.ndarray
    inst_link: list[str]
    inst_class: np.ndarray
    inst_bbox: np.ndarray
    inst_R: np.ndarray
    inst_t: np.ndarray
    inst_size: np.ndarray
    inst_joint_type: list[str]
    inst_joint_axis: np.ndarray
    inst_joint_origin: np.ndarray
    inst_joint_range: np.ndarray
    inst_qpos: np.ndarray
    inst_n_points: np.ndarray


def posed_boxes(info: ObjectInfo, qpos: Mapping[str, float], poses: Mapping[str, np.ndarray] | None = None
                ) -> dict[str, np.ndarray]:
    """part link -> (8,3) world corners (metres) at joint state `qpos` (the rest box moved with its link).
    `poses`: the (4,4) link poses at `qpos` if already computed (`link_poses(info, qpos)`)."""
    if poses is None:
        poses = link_poses(info, qpos)
    out = {}
    for part in info.parts:
        move = poses[part.link] @ np.linalg.inv(info.rest_pose[part.link])
        out[part.link] = transform_box(move, part.bbox)
    return out


def annotate_view(info: ObjectInfo, qpos: Mapping[str, float], cam2world: np.ndarray, xyz: np.ndarray,
                  point_link: np.ndarray, link_names: list[str]) -> ViewLabels:
    """Labels of one view. xyz (N,3) OpenCV camera frame metres; point_link (N,) indices into `link_names`.
    Instances are the object's GAParts with at least one point, numbered densely in annotation order."""
    xyz = np.asarray(xyz)
    point_link = np.asarray(point_link)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or point_link.shape != (len(xyz),):
        raise ValueError(f"xyz must be (N, 3) and point_link (N,), got {xyz.shape} and {point_link.shape}")
    world2cam = np.linalg.inv(cam2world)
    poses = link_poses(info, qpos)
    boxes = posed_boxes(info, qpos, poses)
    n = len(xyz)
    sem = np.zeros(n, np.int8)
    ins = np.full(n, NO_INSTANCE, np.int32)
    coords = np.zeros((n, 3), np.float32)
    name_of = np.asarray(link_names, dtype=object)
    links_of_points = name_of[np.clip(point_link, 0, len(link_names) - 1)]
    links_of_points[point_link < 0] = ""
    rows: dict[str, list] = {k: [] for k in ("link", "cls", "bbox", "R", "t", "S", "jt", "ja", "jo", "jr", "q", "np")}
    for part in info.parts:
        mask = links_of_points == part.link
        if not mask.any():
            continue
        k = len(rows["link"])
        corners = transform_box(world2cam, boxes[part.link])
        R, t, S = box_pose(corners)
        cls = PART_BY_NAME[part.cls].id
        sem[mask] = cls
        ins[mask] = k
        coords[mask] = npcs(xyz[mask], R, t, S)
        jt, axis, origin, limits = joint_frame(info, part.link, poses)
        if jt != "fixed":
            axis = world2cam[:3, :3] @ axis
            origin = world2cam[:3, :3] @ origin + world2cam[:3, 3]
            jname = info.joints[part.link].name
            q = float(qpos.get(jname, 0.0))
        else:
            axis, origin, q = np.zeros(3), np.zeros(3), 0.0
        for key, val in zip(("link", "cls", "bbox", "R", "t", "S", "jt", "ja", "jo", "jr", "q", "np"),
                            (part.link, cls, corners, R, t, S, jt, axis, origin, limits, q, int(mask.sum())),
                            strict=True):
            rows[key].append(val)

    def stack(key: str, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        return np.asarray(rows[key], dtype=dtype).reshape((-1, *shape))

    return ViewLabels(sem, ins, coords, list(rows["link"]), stack("cls", (), np.int8), stack("bbox", (8, 3)),
                      stack("R", (3, 3)), stack("t", (3,)), stack("S", (3,)), list(rows["jt"]), stack("ja", (3,)),
                      stack("jo", (3,)), stack("jr", (2,)), stack("q", ()), stack("np", (), np.int32))
