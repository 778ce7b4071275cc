"""Render: randomised SAPIEN views of every object (the `render` store of DESIGN.md).

Per view V: `rgb` (V,H,W,3) uint8, `depth` (V,H,W) float32 metres (0 = background), `link_seg` (V,H,W) int16 (-1
background, else index into the object's `link_names`), `K` (V,3,3), `cam2world` (V,4,4) OpenCV axes, `qpos`
(V,Dmax) NaN-padded in the order of the object's `joint_names`, `link_pose` (V,Lmax,4,4) world, `ambient`,
`view_object` (V, index into the object table), `view_index` (V, the view's number within its object).
Per object O: `object_id`, `category`, `split`, `path`, `assets_index`, `link_names` (O,Lmax), `joint_names`,
`joint_types` (O,Dmax), `joint_limits` (O,Dmax,2), `n_links`, `n_dof`.
Skipped: objects SAPIEN cannot load, views with NaN depth or the object out of frame or cut off (`obj/view`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np

from pipeline.render.object_views import RenderSpec, render_object_or_skip
from pipeline.seeding import derive_seed
from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from stores.fspath import materialise
from tasks.assets import assets_task
from tasks.base import StageTask


@register_stage_meta
class RenderMeta(StageMeta):
    STAGE = "render"
    image_size: int
    fov_deg: float
    views_per_object: int
    n_views: int


def render_one(spec: RenderSpec) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker: one object's views, its folder first fetched to the local mirror when it lives in a remote root."""
    return render_object_or_skip(dataclasses.replace(spec, folder=str(materialise(spec.folder))))


def _pad_str(rows: list[list[str]], width: int) -> np.ndarray:
    out = np.full((len(rows), max(width, 1)), "", dtype=object)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out.astype(str)


class Render(StageTask):
    """SAPIEN renders: per object `views_per_object` views with random joints, camera and ambient light."""

    STAGE = "render"
    STAGE_VERSION = 1
    CODE = ("pipeline/render", "pipeline/geometry/camera.py", "pipeline/seeding.py", "tasks/render.py")
    PROFILE_FIELDS = ("views_per_object", "image_size", "fov_deg")
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")

    def upstream(self) -> dict[str, StageTask]:
        return {"assets": assets_task(str(self.assets_root), str(self.profile), str(self.store_root))}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        a = inputs["assets"]
        ids, cats, paths, splits = (list(a.read(n)) for n in ("object_id", "category", "path", "split"))
        p = self.prof
        specs = [RenderSpec(str(o), str(c), str(f), p.views_per_object, p.image_size, p.fov_deg,
                            derive_seed(self.seed, "render", str(o))) for o, c, f in zip(ids, cats, paths, strict=True)]
        results = self.map_objects([str(o) for o in ids], render_one, specs, desc="render")
        keys = list(results)
        infos = {k: results.info(k) for k in keys}
        for k in keys:
            for v, reason in infos[k]["skipped_views"]:
                writer.skip(f"{k}/{v}", reason)
        counts = [infos[k]["n_views"] for k in keys]
        V = int(sum(counts))
        L = max((len(infos[k]["link_names"]) for k in keys), default=1)
        D = max((len(infos[k]["joint_names"]) for k in keys), default=1)
        H = W = p.image_size
        arr = {
            "rgb": writer.create("rgb", (V, H, W, 3), np.uint8, ("view", "row", "col", "channel"), (1, H, W, 3)),
            "depth": writer.create("depth", (V, H, W), np.float32, ("view", "row", "col"), (1, H, W)),
            "link_seg": writer.create("link_seg", (V, H, W), np.int16, ("view", "row", "col"), (1, H, W),
                                      fill_value=-1),
            "K": writer.create("K", (V, 3, 3), np.float64, ("view", "i", "j")),
            "cam2world": writer.create("cam2world", (V, 4, 4), np.float64, ("view", "i", "j")),
            "qpos": writer.create("qpos", (V, D), np.float32, ("view", "joint"), fill_value=np.nan),
            "link_pose": writer.create("link_pose", (V, L, 4, 4), np.float64, ("view", "link", "i", "j"),
                                       fill_value=np.nan),
            "ambient": writer.create("ambient", (V,), np.float32, ("view",)),
            "view_index": writer.create("view_index", (V,), np.int32, ("view",)),
        }
        view_object = np.zeros(V, np.int32)
        v0 = 0
        for i, k in enumerate(keys):
            n = counts[i]
            if n == 0:
                continue
            arrays, _ = results[k]
            for name, z in arr.items():
                data = arrays[name]
                if name in ("qpos", "link_pose"):  # padded to the largest object
                    z[v0:v0 + n, : data.shape[1]] = data
                else:
                    z[v0:v0 + n] = data
            view_object[v0:v0 + n] = i
            v0 += n
        writer.write("view_object", view_object, dims=("view",))
        index_of = {str(o): j for j, o in enumerate(ids)}
        writer.write("object_id", keys, dims=("object",))
        writer.write("category", [str(cats[index_of[k]]) for k in keys], dims=("object",))
        writer.write("split", [str(splits[index_of[k]]) for k in keys], dims=("object",))
        writer.write("path", [str(paths[index_of[k]]) for k in keys], dims=("object",))
        writer.write("assets_index", np.array([index_of[k] for k in keys], np.int32), dims=("object",))
        writer.write("link_names", _pad_str([infos[k]["link_names"] for k in keys], L), dims=("object", "link"))
        writer.write("joint_names", _pad_str([infos[k]["joint_names"] for k in keys], D), dims=("object", "joint"))
        writer.write("joint_types", _pad_str([infos[k]["joint_types"] for k in keys], D), dims=("object", "joint"))
        limits = np.full((len(keys), D, 2), np.nan)
        for i, k in enumerate(keys):
            lim = np.asarray(infos[k]["joint_limits"], dtype=np.float64).reshape(-1, 2)
            limits[i, : len(lim)] = lim
        writer.write("joint_limits", limits, dims=("object", "joint", "bound"))
        writer.write("n_links", np.array([len(infos[k]["link_names"]) for k in keys], np.int32), dims=("object",))
        writer.write("n_dof", np.array([len(infos[k]["joint_names"]) for k in keys], np.int32), dims=("object",))
        return RenderMeta(image_size=p.image_size, fov_deg=p.fov_deg, views_per_object=p.views_per_object, n_views=V)
