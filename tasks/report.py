"""RunBenchmark: the root of the DAG. It grows with each stage: every stage that exists is upstream of it."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping

import luigi

from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from tasks.assets import assets_task
from tasks.base import StageTask

log = logging.getLogger(__name__)


@register_stage_meta
class ReportMeta(StageMeta):
    STAGE = "report"
    stages: dict[str, str]
    """upstream stage -> fingerprint of the store this report summarises"""


class RunBenchmark(StageTask):
    """Runs the whole pipeline for the profile and writes a `report` store summarising every upstream store.

    Inputs: every stage store of the profile. Output: `report` store with one row per upstream stage
    (`stage`, `fingerprint`, `objects`, `skipped`) and the summary as JSON in its attributes.
    """

    STAGE = "report"
    STAGE_VERSION = 1
    CODE = ("tasks/report.py",)
    SEEDED = False

    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")

    def upstream(self) -> dict[str, StageTask]:
        # The data, training, evaluation and manipulation stages are added here as they land.
        from tasks.annotate import Annotate
        from tasks.generate import GenerateImages
        from tasks.points import SamplePoints
        from tasks.render import Render

        kw = {"assets_root": self.assets_root, "profile": self.profile, "store_root": self.store_root}
        return {"assets": assets_task(str(self.assets_root), str(self.profile), str(self.store_root)),
                "render": Render(**kw), "points": SamplePoints(**kw), "annotate": Annotate(**kw),
                "generated": GenerateImages(**kw)}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        names = sorted(inputs)
        rows = [{"stage": n, "fingerprint": inputs[n].fingerprint, "objects": inputs[n].meta.n_objects,
                 "skipped": len(inputs[n].meta.skipped)} for n in names]
        writer.write("stage", [r["stage"] for r in rows], dims=("stage",))
        writer.write("fingerprint", [r["fingerprint"] for r in rows], dims=("stage",))
        writer.write("objects", [r["objects"] for r in rows], dims=("stage",))
        writer.write("skipped", [r["skipped"] for r in rows], dims=("stage",))
        writer.attrs["summary"] = json.dumps(rows)
        for r in rows:
            log.info("report: %s", r)
        return ReportMeta(stages={n: inputs[n].fingerprint for n in names})
