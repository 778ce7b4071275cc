"""Render: randomised SAPIEN views of every object (contract `schemas.stages.RENDER`, function
`pipeline.render.object_block.render_block`). Skipped: objects SAPIEN cannot load; views with NaN depth or the
object out of frame or cut off (`<object>/<view>`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pipeline.render.object_block import render_block
from pipeline.seeding import derive_seed
from schemas import RenderMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.runner import ITEM_INDEX, Item, PerItemStage, written


class Render(PerItemStage):
    """SAPIEN renders: per object `views_per_object` views with random joints, camera and ambient light; a
    `closed_view_fraction` of the views with every joint at its modelled, closed position."""

    contract = stages.RENDER
    function = render_block
    PROFILE_FIELDS = ("views_per_object", "image_size", "fov_deg", "closed_view_fraction")

    def upstream(self) -> dict[str, StageTask]:
        return {"assets": self.assets()}

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        a, p = inputs["assets"], self.prof
        rows = zip(*(a.read(n).tolist() for n in ("object_id", "category", "path", "split")), strict=True)
        return [Item(oid, args={"folder": path, "object_id": oid, "category": cat, "n_views": p.views_per_object,
                                "size": p.image_size, "fov_deg": p.fov_deg,
                                "seed": derive_seed(self.seed, "render", oid),
                                "closed_fraction": p.closed_view_fraction}, folders=("folder",),
                     tags={"object_id": oid, "category": cat, "split": split, "path": path, "assets_index": i,
                           "view_object": ITEM_INDEX})
                for i, (oid, cat, path, split) in enumerate(rows)]

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> RenderMeta:
        p = self.prof
        return RenderMeta(image_size=p.image_size, fov_deg=p.fov_deg, views_per_object=p.views_per_object,
                          n_views=len(written(writer, "view_index")))
