"""Annotate's per-object function: labels of every sampled view of one object."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.annotate.view_labels import annotate_view
from pipeline.assets.gapartnet_io import AssetError, read_object
from pipeline.skip import SkipObject

INST_FIELDS = ("inst_class", "inst_bbox", "inst_R", "inst_t", "inst_size", "inst_joint_axis", "inst_joint_origin",
               "inst_joint_range", "inst_qpos", "inst_n_points")


def annotate_object(folder: str, link_names: np.ndarray, joint_names: np.ndarray, qpos: np.ndarray,
                    cam2world: np.ndarray, xyz: np.ndarray, link: np.ndarray, view_ids: np.ndarray
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Label the V sampled views of one object.

    folder: the object's GAPartNet-format folder; link_names (L,) / joint_names (D,) str, padded with "" (the
    render store's order); qpos (V,D) per view; cam2world (V,4,4) OpenCV axes; xyz (V,N,3) camera-frame metres;
    link (V,N) int16 link index per point; view_ids (V,) the views' indices in the points store.
    Returns sem (V,N) int8, ins (V,N) int32 (-100 none), npcs (V,N,3) float32, view_has_part (V,) bool (some
    point belongs to a GAPart), and per instance I (all views):
    inst_view (I,) int64, inst_index (I,) int32, inst_link, inst_joint_type (I,) str and `INST_FIELDS` (boxes,
    poses and joints in the camera frame, metres). An unreadable folder raises SkipObject.
    """
    try:
        info = read_object(folder)
    except AssetError as exc:
        raise SkipObject(str(exc)) from None
    links = [str(s) for s in link_names if s]
    joints = [str(s) for s in joint_names if s]
    out: dict[str, list[Any]] = {k: [] for k in ("sem", "ins", "npcs", "inst_view", "inst_index", "inst_link",
                                                 "inst_joint_type", *INST_FIELDS)}
    for i, v in enumerate(np.asarray(view_ids).tolist()):
        q = dict(zip(joints, np.asarray(qpos[i][: len(joints)], dtype=np.float64), strict=True))
        lab = annotate_view(info, q, np.asarray(cam2world[i]), np.asarray(xyz[i], np.float64), np.asarray(link[i]),
                            links)
        out["sem"].append(lab.sem)
        out["ins"].append(lab.ins)
        out["npcs"].append(lab.npcs)
        n_inst = len(lab.inst_link)
        out["inst_view"].append(np.full(n_inst, v, np.int64))
        out["inst_index"].append(np.arange(n_inst, dtype=np.int32))
        out["inst_link"] += lab.inst_link
        out["inst_joint_type"] += lab.inst_joint_type
        for f in INST_FIELDS:
            out[f].append(getattr(lab, f))
    arrays = {name: np.stack(out[name]) for name in ("sem", "ins", "npcs")}
    arrays["view_has_part"] = np.asarray((arrays["ins"] >= 0).any(1), dtype=bool)
    for name in ("inst_view", "inst_index", *INST_FIELDS):
        arrays[name] = np.concatenate(out[name])
    arrays["inst_link"] = np.asarray(out["inst_link"], dtype=str)
    arrays["inst_joint_type"] = np.asarray(out["inst_joint_type"], dtype=str)
    return arrays, {"n_instances": len(out["inst_link"])}
