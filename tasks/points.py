"""SamplePoints: per view, back-project the foreground and farthest-point-sample N points (contract
`schemas.stages.POINTS`, function `pipeline.points.object_points.sample_object`). Views with fewer foreground
pixels than N are skipped; views and objects skipped upstream stay skipped with their reason."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pipeline.points.object_points import sample_object
from schemas import PointsMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask, views_by_object
from tasks.render import Render
from tasks.runner import Item, PerItemStage, written


class SamplePoints(PerItemStage):
    """Back-projection and exact farthest point sampling of `n_points` per view."""

    contract = stages.POINTS
    function = sample_object
    PROFILE_FIELDS = ("n_points",)
    SEEDED = False

    def upstream(self) -> dict[str, StageTask]:
        return {"render": self.clone(Render)}

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        r = inputs["render"]
        by_object, number = views_by_object(r.read("view_object")), r.read("view_index")
        out = []
        for o, oid in enumerate(r.read("object_id").tolist()):
            views = by_object.get(o, [])
            span = slice(views[0], views[-1] + 1) if views else slice(0, 0)  # an object's views are contiguous
            out.append(Item(oid, args={"view_ids": views, "view_numbers": number[span].tolist(),
                                       "n_points": self.prof.n_points},
                            reads={k: ("render", k, span) for k in ("depth", "K", "rgb", "link_seg")},
                            tags={"view_object": o}))
        return out

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> PointsMeta:
        writer.carry_skipped(inputs["render"])
        return PointsMeta(n_points=self.prof.n_points, n_views=len(written(writer, "radius")))
