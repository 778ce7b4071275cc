"""RunBenchmark: the root of the DAG (whole-store stage, contract `schemas.stages.REPORT`): reads what the report shows
from every upstream store, writes `report.md` and its figures (`pipeline.report.report_markdown`), prints the path."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from typing import Any

import luigi
import numpy as np

from pipeline.choices import parse_choices
from pipeline.report import report_markdown as rm
from pipeline.report.learned_report import LearnedSummary, bc_summary, where2act_summary
from pipeline.report.tolerance_report import cell_params, grid_cells, success_by_cell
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
from tasks.train_bc import TrainBehaviourCloning
from tasks.train_perception import TrainPerception
from tasks.train_teacher import TrainTeacher2D
from tasks.train_where2act import TrainWhere2act

log = logging.getLogger(__name__)


def learned_summaries(inputs: Mapping[str, Store], seconds: Mapping[str, Any], learned: list[str]
                      ) -> dict[str, LearnedSummary]:
    """The report's summary of each learned baseline in `learned`, from its upstream stores' metas and times."""
    out: dict[str, LearnedSummary] = {}
    for n in learned:
        fit, label = inputs[f"policy_{n}"].stage_meta or {}, rm.METHOD_LABELS[n]
        own = {k: np.asarray(inputs[f"train_{n}"].read(k)) for k in ("task", "split", "success")}
        if n == "where2act":
            out[label] = where2act_summary(inputs["trials"].stage_meta or {}, seconds.get("trials"), fit,
                                           seconds.get("policy_where2act"), own)
        else:
            out[label] = bc_summary(seconds.get("oracle_train"), fit, seconds.get("policy_maniskill"), own)
    return out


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

    def chosen(self) -> list[str]:
        """`--methods` parsed (`parse_choices`: ValueError naming the choices for an unknown one)."""
        return parse_choices(str(self.methods), [*rm.METHOD_RUNS, *rm.LEARNED_RUNS], "--methods")

    def method_runs(self) -> dict[str, dict[str, Any]]:
        """The perception rows asked for by `--methods`, in `rm.METHOD_RUNS` order."""
        chosen = self.chosen()
        return {n: p for n, p in rm.METHOD_RUNS.items() if n in chosen}

    def learned_runs(self) -> dict[str, dict[str, Any]]:
        """The learned baselines asked for by `--methods`, in `rm.LEARNED_RUNS` order."""
        chosen = self.chosen()
        return {n: p for n, p in rm.LEARNED_RUNS.items() if n in chosen}

    def own_params(self) -> dict[str, Any]:  # "disco,baseline" is the report "baseline,disco" is
        return {**super().own_params(), "methods": [*self.method_runs(), *self.learned_runs()]}

    def upstream(self) -> dict[str, StageTask]:
        runs = self.method_runs()
        up: dict[str, StageTask] = {
            "assets": self.assets(), "render": self.clone(Render), "points": self.clone(SamplePoints),
            "annotate": self.clone(Annotate), "generated": self.clone(GenerateImages),
            **{f"perception_{n}": self.clone(TrainPerception, **params) for n, params in runs.items()},
            **{f"evaluate_{n}": self.clone(Evaluate, **params) for n, params in runs.items()},
            "manipulation_oracle": self.clone(ManipulationBenchmark, **ORACLE),
            **{f"manipulation_{name}": self.clone(ManipulationBenchmark, **params) for name, params in runs.items()},
            **{f"tolerance_{i}": self.clone(ManipulationBenchmark, **{**ORACLE, **cell_params(g)})
               for i, g in enumerate(self.prof.tolerance_grid if self.tolerance else [])},
            **{f"manipulation_{n}": self.clone(ManipulationBenchmark, **params) for n, params in
               self.learned_runs().items()},
            **{f"train_{n}": self.clone(ManipulationBenchmark, **params, splits="train") for n, params in
               self.learned_runs().items()}}
        learned = self.learned_runs()
        if learned:
            up["oracle_train"] = self.clone(ManipulationBenchmark, **{**ORACLE, "splits": "train"})
        if "where2act" in learned:
            up["trials"], up["policy_where2act"] = self.clone(CollectTrials), self.clone(TrainWhere2act)
        if "maniskill" in learned:
            up["policy_maniskill"] = self.clone(TrainBehaviourCloning)
        if any(up[f"perception_{n}"].distills for n in runs):  # type: ignore[attr-defined]
            up["teacher"] = self.clone(TrainTeacher2D)
        return up

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> ReportMeta:
        rows, training = rm.stage_summary({n: (s.fingerprint, s.meta.n_objects, len(s.meta.skipped), s.stage_meta)
                                           for n, s in inputs.items()})
        for name in ("stage", "fingerprint", "objects", "skipped"):
            writer.write(name, [r[name] for r in rows], dims=("stage",))
        writer.attrs["summary"], writer.attrs["training"] = json.dumps(rows), json.dumps(training)
        runs = self.method_runs()
        evaluated = {n: {k: np.asarray(inputs[f"evaluate_{n}"].read(k)) for k in rm.TABLE1_COLUMNS} for n in runs}
        learned = self.learned_runs()
        manip = {n: {k: np.asarray(inputs[f"manipulation_{n}"].read(k)) for k in rm.EPISODE_COLUMNS +
                     (rm.FRAME_COLUMNS if n == "oracle" else ())} for n in ("oracle", *learned, *runs)}
        table1, table2, by_label = rm.report_tables(evaluated, manip)
        (writer.path / "table1.md").write_text(table1)
        writer.attrs["table1"], writer.attrs["table2"] = table1, table2
        log.info("report: Table 1\n%s\nTable 2\n%s\nstages %s; training %s", table1, table2, rows, training)
        gen, ren = inputs["generated"], inputs["render"]
        samples = rm.sample_views(ren["rgb"], gen["rgb"], gen["prompt"], ren.read("category"), ren.read("object_id"),
                                  ren.read("view_object"))
        poses = {rm.METHOD_LABELS[n]: p.read_text() for n in runs if (p := inputs[f"evaluate_{n}"].path / "pose.md").is_file()}
        seconds = {n: inputs[n].group.attrs.get("build_seconds") for n in inputs}
        tolerance = success_by_cell({c: {k: inputs[f"tolerance_{i}"].read(k) for k in ("task", "success")}
                                     for i, c in enumerate(grid_cells(self.prof.tolerance_grid if self.tolerance else []))})
        figures = rm.method_figures({n: (inputs[f"perception_{n}"].path, inputs[f"evaluate_{n}"].path) for n in runs})
        report = rm.ReportInputs(self.profile_name, rows, seconds, training, table1, table2, by_label,
                                 rm.METHOD_LABELS["oracle"], poses, samples, tolerance, figures,
                                 learned_summaries(inputs, seconds, list(learned)))
        for name, content in rm.report_files(report).items():  # on whatever filesystem the root is
            (writer.path / name).write_bytes(content)
        return ReportMeta(stages={n: inputs[n].fingerprint for n in inputs})

    def run(self) -> None:
        super().run()
        path = self.output().open(verify="quick").path / "report.md"
        log.info("report: %s", path)
        print(f"report: {path}")  # noqa: T201 - the one line a user of `make benchmark` looks for
