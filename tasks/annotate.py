"""Annotate: per point semantic / instance / NPCS, per instance posed box, pose and joint, for the same views as
`points` in the same order (contract `schemas.stages.ANNOTATE`, function
`pipeline.annotate.object_labels.annotate_object`). Camera frame, metres."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pipeline.annotate.object_labels import annotate_object
from pipeline.assets.taxonomy import PART_NAMES
from schemas import AnnotateMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask, views_by_object
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.runner import Item, PerItemStage, written


class Annotate(PerItemStage):
    """Per-point labels and per-part poses and joints for every sampled view."""

    contract = stages.ANNOTATE
    function = annotate_object
    SEEDED = False

    def upstream(self) -> dict[str, StageTask]:
        return {"points": self.clone(SamplePoints), "render": self.clone(Render)}

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p, r = inputs["points"], inputs["render"]
        render_view, ids, paths = p.read("render_view"), r.read("object_id"), r.read("path")
        out = []
        for o, views in views_by_object(p.read("view_object")).items():
            span, rv = slice(views[0], views[-1] + 1), render_view[views[0]:views[-1] + 1].tolist()
            out.append(Item(str(ids[o]), args={"folder": str(paths[o]), "view_ids": views}, folders=("folder",),
                            reads={"link_names": ("render", "link_names", o), "qpos": ("render", "qpos", rv),
                                   "joint_names": ("render", "joint_names", o), "xyz": ("points", "xyz", span),
                                   "cam2world": ("render", "cam2world", rv), "link": ("points", "link", span)}))
        return out

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> AnnotateMeta:
        writer.carry_skipped(inputs["points"])
        cls = written(writer, "inst_class")
        has_part = written(writer, "view_has_part")
        return AnnotateMeta(n_views=len(has_part), n_views_without_part=int((~has_part).sum()), n_instances=len(cls),
                            instances_per_class={PART_NAMES[c]: int((cls == c).sum()) for c in range(1, 10)})
