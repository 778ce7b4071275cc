"""RunBenchmark: the root of the DAG (whole-store stage, contract `schemas.stages.REPORT`): reads what the report shows
from every upstream store, writes `report.md` and its figures (`pipeline.report.report_markdown`), prints the path."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from typing import Any

import luigi

from pipeline.report import report_markdown as rm
from pipeline.report.tolerance_report import cell_params
from schemas import ReportMeta
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.evaluate import Evaluate
from tasks.generate import GenerateImages
from tasks.interaction import CollectTrials
from tasks.manipulation import ORACLE, ManipulationBenchmark
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.report_inputs import read_report_inputs
from tasks.train_bc import TrainBehaviourCloning
from tasks.train_perception import TrainPerception
from tasks.train_teacher import TrainTeacher2D
from tasks.train_where2act import TrainWhere2act

log = logging.getLogger(__name__)


class RunBenchmark(StageTask):
    """Runs the whole pipeline for the profile and writes a `report` store summarising every upstream store: one
    row per upstream stage (`stage`, `fingerprint`, `objects`, `skipped`), the summary as JSON in its attributes."""

    STAGE = "report"
    SEEDED = False
    methods = luigi.Parameter(default=",".join([*rm.METHOD_RUNS, *rm.LEARNED_RUNS]),
                              description="comma-separated trained rows of the report, of "
                              f"{', '.join([*rm.METHOD_RUNS, *rm.LEARNED_RUNS])} (the oracle always runs)")
    tolerance = luigi.BoolParameter(default=True, parsing=luigi.BoolParameter.EXPLICIT_PARSING,
                                    description="run the profile's tolerance grid (noisy oracles on train)")

    def runs(self) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """The perception rows and the learned baselines asked for by `--methods` (`rm.chosen_runs`)."""
        return rm.chosen_runs(str(self.methods))

    def own_params(self) -> dict[str, Any]:  # "disco,baseline" is the report "baseline,disco" is
        return {**super().own_params(), "methods": [n for r in self.runs() for n in r]}

    def upstream(self) -> dict[str, StageTask]:
        runs, learned = self.runs()
        up: dict[str, StageTask] = {
            "assets": self.assets(), "render": self.clone(Render), "points": self.clone(SamplePoints),
            "annotate": self.clone(Annotate), "generated": self.clone(GenerateImages),
            **{f"perception_{n}": self.clone(TrainPerception, **params) for n, params in runs.items()},
            **{f"evaluate_{n}": self.clone(Evaluate, **params) for n, params in runs.items()},
            "manipulation_oracle": self.clone(ManipulationBenchmark, **ORACLE),
            **{f"manipulation_{n}": self.clone(ManipulationBenchmark, **params) for n, params in
               {**runs, **learned}.items()},
            **{f"tolerance_{i}": self.clone(ManipulationBenchmark, **{**ORACLE, **cell_params(g)})
               for i, g in enumerate(self.prof.tolerance_grid if self.tolerance else [])},
            **{f"train_{n}": self.clone(ManipulationBenchmark, **params, splits="train") for n, params in
               learned.items()},
            **{f"policy_{n}": self.clone(TrainWhere2act if n == "where2act" else TrainBehaviourCloning)
               for n in learned}}
        if learned:
            up["oracle_train"] = self.clone(ManipulationBenchmark, **{**ORACLE, "splits": "train"})
        if "where2act" in learned:
            up["trials"] = self.clone(CollectTrials)
        if any(up[f"perception_{n}"].distills for n in runs):  # type: ignore[attr-defined]
            up["teacher"] = self.clone(TrainTeacher2D)
        return up

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> ReportMeta:
        rows, training = rm.stage_summary({n: (s.fingerprint, s.meta.n_objects, len(s.meta.skipped), s.stage_meta)
                                           for n, s in inputs.items()})
        for name in ("stage", "fingerprint", "objects", "skipped"):
            writer.write(name, [r[name] for r in rows], dims=("stage",))
        writer.attrs["summary"], writer.attrs["training"] = json.dumps(rows), json.dumps(training)
        report = read_report_inputs(inputs, self.profile_name, *self.runs(), rows, training,
                                    self.prof.tolerance_grid if self.tolerance else [])
        (writer.path / "table1.md").write_text(report.table1)
        writer.attrs["table1"], writer.attrs["table2"] = report.table1, report.table2
        for name, content in rm.report_files(report).items():  # on whatever filesystem the root is
            (writer.path / name).write_bytes(content)
        return ReportMeta(stages={n: inputs[n].fingerprint for n in inputs})

    def run(self) -> None:
        super().run()
        path = self.output().open(verify="quick").path / "report.md"
        log.info("report: %s", path)
        print(f"report: {path}")  # noqa: T201 - the one line a user of `make benchmark` looks for
