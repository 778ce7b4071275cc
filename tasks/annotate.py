"""Annotate: per point semantic / instance / NPCS, per instance posed box, pose and joint (the `annotate` store).

Same V views as `points`, same order. Per point: `sem` (V,N) int8 (0 others, 1-9), `ins` (V,N) int32 (-100 none),
`npcs` (V,N,3) float32. Per instance I: `inst_view`, `inst_index` (its value in `ins`), `inst_class`, `inst_link`,
`inst_bbox` (I,8,3) camera frame GAPartNet corner order, `inst_R`, `inst_t`, `inst_size`, `inst_joint_type`,
`inst_joint_axis`, `inst_joint_origin`, `inst_joint_range`, `inst_qpos`, `inst_n_points`. All in the view's OpenCV
camera frame, metres (undo nothing: the points store keeps the unit-ball centre and radius).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np
import zarr

from pipeline.assets.gapartnet_io import AssetError, read_object
from pipeline.geometry.labels import annotate_view
from pipeline.skip import SkipObject
from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from stores.fspath import materialise
from tasks.base import StageTask, views_by_object
from tasks.points import SamplePoints
from tasks.render import Render

INST_FIELDS = ("inst_class", "inst_bbox", "inst_R", "inst_t", "inst_size", "inst_joint_axis", "inst_joint_origin",
               "inst_joint_range", "inst_qpos", "inst_n_points")


@register_stage_meta
class AnnotateMeta(StageMeta):
    STAGE = "annotate"
    n_views: int
    n_instances: int
    instances_per_class: dict[str, int]


def annotate_object(job: tuple[str, str, int, list[int]]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker: (render path, points path, object index, point-view indices) -> labels of those views."""
    render_path, points_path, obj, views = job
    r: Any = zarr.open_group(render_path, mode="r")
    pts: Any = zarr.open_group(points_path, mode="r")
    try:
        info = read_object(materialise(str(r["path"][obj])))
    except AssetError as exc:
        raise SkipObject(str(exc)) from None
    link_names = [str(s) for s in r["link_names"][obj] if s]
    joint_names = [str(s) for s in r["joint_names"][obj] if s]
    out: dict[str, list] = {k: [] for k in ("sem", "ins", "npcs", "inst_view", "inst_index", "inst_link",
                                            "inst_joint_type", *INST_FIELDS)}
    for v in views:
        rv = int(pts["render_view"][v])
        qpos = dict(zip(joint_names, np.asarray(r["qpos"][rv][: len(joint_names)], dtype=np.float64), strict=True))
        lab = annotate_view(info, qpos, np.asarray(r["cam2world"][rv]), np.asarray(pts["xyz"][v], np.float64),
                            np.asarray(pts["link"][v]), link_names)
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
    for name in ("inst_view", "inst_index", *INST_FIELDS):
        arrays[name] = np.concatenate(out[name])
    arrays["inst_link"] = np.asarray(out["inst_link"], dtype=str)
    arrays["inst_joint_type"] = np.asarray(out["inst_joint_type"], dtype=str)
    return arrays, {"n_views": len(views), "n_instances": len(out["inst_link"])}


class Annotate(StageTask):
    """Per-point labels and per-part poses and joints for every sampled view."""

    STAGE = "annotate"
    STAGE_VERSION = 1
    CODE = ("pipeline/geometry/labels.py", "pipeline/geometry/kinematics.py", "pipeline/geometry/npcs.py",
            "pipeline/geometry/boxes.py", "pipeline/assets/gapartnet_io.py", "tasks/annotate.py")
    SEEDED = False
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")

    def upstream(self) -> dict[str, StageTask]:
        kw = {"assets_root": self.assets_root, "profile": self.profile, "store_root": self.store_root}
        return {"points": SamplePoints(**kw), "render": Render(**kw)}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        from pipeline.assets.taxonomy import PART_NAMES

        p, r = inputs["points"], inputs["render"]
        writer.carry_skipped(p)
        view_object = p.read("view_object")
        object_ids = list(r.read("object_id"))
        V, N = p["xyz"].shape[:2]
        jobs, keys = [], []
        for o, views in views_by_object(view_object).items():
            jobs.append((str(r.path), str(p.path), o, views))
            keys.append(str(object_ids[o]))
        results = self.map_objects(keys, annotate_object, jobs, desc="annotate")
        sem = writer.create("sem", (V, N), np.int8, ("view", "point"))
        ins = writer.create("ins", (V, N), np.int32, ("view", "point"), fill_value=-100)
        coords = writer.create("npcs", (V, N, 3), np.float32, ("view", "point", "xyz"))
        inst: dict[str, list[np.ndarray]] = {}
        for key, job in zip(keys, jobs, strict=True):
            if key not in results:
                continue
            arrays, _ = results[key]
            views = job[3]
            # an object's views are contiguous in the points store
            v0, v1 = views[0], views[-1] + 1
            sem[v0:v1] = arrays["sem"]
            ins[v0:v1] = arrays["ins"]
            coords[v0:v1] = arrays["npcs"]
            for name in ("inst_view", "inst_index", "inst_link", "inst_joint_type", *INST_FIELDS):
                inst.setdefault(name, []).append(arrays[name])
        dims = {"inst_bbox": ("instance", "corner", "xyz"), "inst_R": ("instance", "i", "j"),
                "inst_t": ("instance", "xyz"), "inst_size": ("instance", "xyz"),
                "inst_joint_axis": ("instance", "xyz"), "inst_joint_origin": ("instance", "xyz"),
                "inst_joint_range": ("instance", "bound")}
        n_inst = 0
        for name, parts in inst.items():
            data = np.concatenate(parts) if parts else np.zeros(0)
            n_inst = len(data)
            writer.write(name, data, dims=dims.get(name, ("instance",)))
        classes = np.concatenate(inst["inst_class"]) if inst else np.zeros(0, np.int8)
        return AnnotateMeta(n_views=int(V), n_instances=n_inst,
                            instances_per_class={PART_NAMES[c]: int((classes == c).sum()) for c in range(1, 10)})
