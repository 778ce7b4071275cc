"""SamplePoints: per view, back-project the foreground and farthest-point-sample N points (the `points` store).

Arrays (V views kept, in render order): `render_view` (V) index into the render store, `view_object` (V) index into
the render store's object table, `xyz` (V,N,3) float32 OpenCV camera frame metres, `rgb` (V,N,3) uint8, `pixel`
(V,N,2) int32 (row, col), `link` (V,N) int16 (index into the object's link_names), `center` (V,3), `radius` (V):
the unit-ball normalisation ((xyz - center) / radius). Views with fewer foreground pixels than N are skipped.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np
import zarr

from pipeline.geometry.sampling import sample_view
from pipeline.skip import SkipObject
from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from tasks.base import StageTask, views_by_object
from tasks.render import Render


@register_stage_meta
class PointsMeta(StageMeta):
    STAGE = "points"
    n_points: int
    n_views: int


def sample_object(job: tuple[str, list[int], int]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker: (render store path, view indices, N) -> stacked samples of the usable views, and the skipped ones."""
    path, views, n = job
    g: Any = zarr.open_group(path, mode="r")
    out: dict[str, list[Any]] = {k: [] for k in ("xyz", "rgb", "pixel", "link", "center", "radius",
                                                         "render_view")}
    skipped = []
    for v in views:
        try:
            s = sample_view(g["depth"][v], g["K"][v], g["rgb"][v], g["link_seg"][v], n)
        except SkipObject as exc:
            skipped.append((int(v), str(exc)))
            continue
        for k, val in s.items():
            out[k].append(val)
        out["render_view"].append(np.int64(v))
    shapes = {"xyz": (0, n, 3), "rgb": (0, n, 3), "pixel": (0, n, 2), "link": (0, n), "center": (0, 3),
              "radius": (0,), "render_view": (0,)}
    arrays = {k: (np.stack(v) if v else np.zeros(shapes[k])) for k, v in out.items()}
    return arrays, {"skipped_views": skipped, "n_views": len(out["xyz"])}


class SamplePoints(StageTask):
    """Back-projection and exact farthest point sampling of `n_points` per view."""

    STAGE = "points"
    STAGE_VERSION = 1
    CODE = ("pipeline/geometry/sampling.py", "pipeline/geometry/fps.py", "pipeline/geometry/camera.py",
            "tasks/points.py")
    PROFILE_FIELDS = ("n_points",)
    SEEDED = False
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")

    def upstream(self) -> dict[str, StageTask]:
        return {"render": Render(assets_root=self.assets_root, profile=self.profile, store_root=self.store_root)}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        r = inputs["render"]
        n = self.prof.n_points
        writer.carry_skipped(r)  # views and objects skipped upstream stay skipped, with the same reason
        view_object = r.read("view_object")
        view_index = r.read("view_index")
        object_ids = list(r.read("object_id"))
        jobs, keys = [], []
        by_object = views_by_object(view_object)
        for o, oid in enumerate(object_ids):
            jobs.append((str(r.path), by_object.get(o, []), n))
            keys.append(str(oid))
        results = self.map_objects(keys, sample_object, jobs, desc="sample points")
        infos = {k: results.info(k) for k in results}
        V = int(sum(i["n_views"] for i in infos.values()))
        z = {
            "xyz": writer.create("xyz", (V, n, 3), np.float32, ("view", "point", "xyz")),
            "rgb": writer.create("rgb", (V, n, 3), np.uint8, ("view", "point", "channel")),
            "pixel": writer.create("pixel", (V, n, 2), np.int32, ("view", "point", "rowcol")),
            "link": writer.create("link", (V, n), np.int16, ("view", "point")),
            "center": writer.create("center", (V, 3), np.float64, ("view", "xyz")),
            "radius": writer.create("radius", (V,), np.float64, ("view",)),
            "render_view": writer.create("render_view", (V,), np.int64, ("view",)),
        }
        v0 = 0
        for k in results:
            for v, reason in infos[k]["skipped_views"]:
                writer.skip(f"{k}/{int(view_index[v])}", reason)
            m = infos[k]["n_views"]
            if m == 0:
                continue
            arrays, _ = results[k]
            for name, arr in z.items():
                arr[v0:v0 + m] = arrays[name]
            v0 += m
        rv = np.asarray(z["render_view"][...]) if V else np.zeros(0, np.int64)
        writer.write("view_object", view_object[rv] if V else np.zeros(0, np.int32), dims=("view",))
        return PointsMeta(n_points=n, n_views=V)
