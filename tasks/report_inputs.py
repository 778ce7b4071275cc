"""What `RunBenchmark`'s report reads of its upstream stores (`tasks.report`): every table's columns, the sample
views, pose tables, figures and build times, as the values `pipeline.report.report_markdown.ReportInputs` holds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.report import report_markdown as rm
from pipeline.report.learned_report import learned_summaries
from pipeline.report.tolerance_report import grid_cells, success_by_cell
from stores import Store


def read_report_inputs(inputs: Mapping[str, Store], profile: str, runs: Mapping[str, Any], learned: Mapping[str, Any],
                       rows: Sequence[Mapping[str, Any]], training: Mapping[str, Mapping[str, Any]],
                       grid: Sequence[str]) -> rm.ReportInputs:
    """The report's values from the upstream stores by report name (`RunBenchmark.upstream`): `runs` the perception
    rows, `learned` the learned baselines, `rows` and `training` the stage summary, `grid` the tolerance cells."""
    evaluated = {n: {k: np.asarray(inputs[f"evaluate_{n}"].read(k)) for k in rm.TABLE1_COLUMNS} for n in runs}
    manip = {n: {k: np.asarray(inputs[f"manipulation_{n}"].read(k)) for k in rm.EPISODE_COLUMNS +
                 (rm.FRAME_COLUMNS if n == "oracle" else ())} for n in ("oracle", *learned, *runs)}
    table1, table2, by_label = rm.report_tables(evaluated, manip)
    gen, ren = inputs["generated"], inputs["render"]
    samples = rm.sample_views(ren["rgb"], gen["rgb"], gen["prompt"], ren.read("category"), ren.read("object_id"),
                              ren.read("view_object"))
    poses = {rm.METHOD_LABELS[n]: p.read_text() for n in runs if (p := inputs[f"evaluate_{n}"].path / "pose.md").is_file()}
    seconds = {n: inputs[n].group.attrs.get("build_seconds") for n in inputs}
    tolerance = success_by_cell({c: {k: inputs[f"tolerance_{i}"].read(k) for k in ("task", "success")}
                                 for i, c in enumerate(grid_cells(grid))})
    figures = rm.method_figures({n: (inputs[f"perception_{n}"].path, inputs[f"evaluate_{n}"].path) for n in runs})
    own = {n: {k: np.asarray(inputs[f"train_{n}"].read(k)) for k in ("task", "split", "success")} for n in learned}
    summaries = learned_summaries({n: rm.METHOD_LABELS[n] for n in learned}, inputs["trials"].stage_meta or {}
                                  if "trials" in inputs else {},
                                  {n: inputs[f"policy_{n}"].stage_meta or {} for n in learned}, seconds, own)
    return rm.ReportInputs(profile, rows, seconds, training, table1, table2, by_label, rm.METHOD_LABELS["oracle"],
                           poses, samples, tolerance, figures, summaries)
