"""RunBenchmark: the root of the DAG (a whole-store stage, contract `schemas.stages.REPORT`). It grows with each
stage: every stage that exists is upstream of it."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping

from schemas import ReportMeta
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.generate import GenerateImages
from tasks.points import SamplePoints
from tasks.render import Render

log = logging.getLogger(__name__)


class RunBenchmark(StageTask):
    """Runs the whole pipeline for the profile and writes a `report` store summarising every upstream store: one
    row per upstream stage (`stage`, `fingerprint`, `objects`, `skipped`), the summary as JSON in its attributes."""

    STAGE = "report"
    SEEDED = False

    def upstream(self) -> dict[str, StageTask]:
        # The training, evaluation and manipulation stages are added here as they land.
        return {"assets": self.assets(), "render": self.clone(Render), "points": self.clone(SamplePoints),
                "annotate": self.clone(Annotate), "generated": self.clone(GenerateImages)}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> ReportMeta:
        rows = [{"stage": n, "fingerprint": inputs[n].fingerprint, "objects": inputs[n].meta.n_objects,
                 "skipped": len(inputs[n].meta.skipped)} for n in sorted(inputs)]
        for name in ("stage", "fingerprint", "objects", "skipped"):
            writer.write(name, [r[name] for r in rows], dims=("stage",))
        writer.attrs["summary"] = json.dumps(rows)
        for r in rows:
            log.info("report: %s", r)
        return ReportMeta(stages={n: inputs[n].fingerprint for n in inputs})
